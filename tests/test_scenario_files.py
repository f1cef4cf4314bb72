"""Scenario files written from scratch, and files that are not text."""

from __future__ import annotations

import json
import tomllib
from dataclasses import replace
from pathlib import Path

import pytest
from support.paths import ROOT

from catenary_fe.errors import InputError
from orchestrator.scenario import (
    FmuMapping,
    apply_overrides,
    load_scenario,
    parse_scenario,
    resolve_relative,
    scenario_table,
    scenario_text,
    toml_text,
)

PAPER = ROOT / "scenarios" / "paper.toml"


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def problems(path) -> list[str]:
    with pytest.raises(InputError) as ei:
        load_scenario(path)
    return ei.value.problems


# --------------------------------------------------------------------------- item 1: extends

def test_extends_builtin_overrides_key_by_key(tmp_path):
    f = write(tmp_path / "my_line.toml", 'extends = "paper"\n'
              "[simulation]\nspeed_kmh = 350.0\n"
              "[catenary.messenger]\ntension_N = 15000.0\n"
              "[pantograph.parameters]\nm1 = 7.0\n")
    sc, paper = load_scenario(f), load_scenario()
    assert sc.simulation.speed_kmh == 350.0 and sc.catenary.messenger.tension_N == 15000.0
    assert sc.catenary.messenger.mass_per_length_kg_m == \
        paper.catenary.messenger.mass_per_length_kg_m
    assert sc.catenary.contact_wire == paper.catenary.contact_wire
    assert sc.pantograph.parameters == dict(paper.pantograph.parameters, m1=7.0)  # key by key
    assert sc.simulation.eval_first_span == paper.simulation.eval_first_span
    # name and description describe a file: not inherited
    assert sc.name == "my_line" and sc.description == ""
    assert sc.extends_chain == ("builtin:paper.toml",)


def test_extends_chain_by_path_and_relative_fmu(tmp_path):
    write(tmp_path / "base" / "line.toml", 'extends = "paper"\nname = "line"\n'
          '[pantograph]\nfmu = "vendor/x.fmu"\n[pantograph.parameters]\n"p.a" = 1.0\n'
          "[catenary]\nn_spans = 8\n")
    child = write(tmp_path / "studies" / "fast.toml", 'extends = "../base/line.toml"\n'
                  "[simulation]\nspeed_kmh = 400.0\n")
    sc = load_scenario(child)
    assert sc.catenary.n_spans == 8 and sc.simulation.speed_kmh == 400.0
    assert sc.name == "fast" and sc.pantograph.parameters == {"p.a": 1.0}
    assert sc.extends_chain == (str(tmp_path / "studies" / "../base/line.toml"),
                                "builtin:paper.toml")
    # a relative FMU path stays relative to the file that gave it
    assert resolve_relative(sc, sc.pantograph.fmu).resolve() == \
        (tmp_path / "base" / "vendor" / "x.fmu").resolve()


def test_extends_cycle_is_an_error_naming_the_files(tmp_path):
    a = write(tmp_path / "a.toml", 'extends = "b.toml"\n')
    write(tmp_path / "b.toml", 'extends = "c.toml"\n')
    write(tmp_path / "c.toml", 'extends = "a.toml"\n')
    (p,) = problems(a)
    assert "extends: a cycle" in p and "a.toml -> " in p and "b.toml -> " in p \
        and "c.toml -> " in p and p.rstrip().endswith("a.toml")
    write(tmp_path / "self.toml", 'extends = "self.toml"\n')
    assert "a cycle" in problems(tmp_path / "self.toml")[0]


@pytest.mark.parametrize("value, msg", [
    ('"nosuch"', "cannot read scenario file"),
    ('"builtin:nosuch"', "no built-in scenario 'nosuch'; built-in: en50318_2002, paper"),
    ("3", "extends: expected the name of a built-in scenario (en50318_2002, paper) or a "
          "path"),
    ('""', "extends: expected the name"),
])
def test_extends_bad_reference(tmp_path, value, msg):
    (p,) = problems(write(tmp_path / "s.toml", f"extends = {value}\n"))
    assert p.startswith(f"{tmp_path / 's.toml'}: extends") and msg in p


def test_problem_in_an_inherited_key_names_the_parent(tmp_path):
    write(tmp_path / "base.toml", 'extends = "paper"\n[catenary]\nstager_m = 0.3\n'
          "[catenary.messenger]\ntension_N = -1.0\n")
    child = write(tmp_path / "child.toml", 'extends = "base.toml"\n[simulation]\nspedd = 1\n')
    p = "\n".join(problems(child))
    base = str(tmp_path / "base.toml")
    assert f"{base}: catenary.stager_m: unknown key; did you mean 'stagger_m'? (inherited by " \
        f"{child})" in p
    assert f"{base}: catenary.messenger.tension_N: must be > 0" in p
    assert f"{child}: simulation.spedd: unknown key" in p


def test_switching_the_fmu_drops_the_parents_parameters_and_mapping(tmp_path):
    """The documented rule: another pantograph.fmu starts from its own parameters and the
    default mapping; the static force (the running condition) is inherited."""
    f = write(tmp_path / "v.toml", 'extends = "paper"\n[pantograph]\nfmu = '
              '"builtin:Panto2Mass_C"\n[pantograph.mapping]\ncontact_force = "panto.Fc_in"\n')
    sc, paper = load_scenario(f), load_scenario()
    assert paper.pantograph.parameters and sc.pantograph.parameters == {}
    assert sc.pantograph.mapping == FmuMapping(contact_force="panto.Fc_in")
    assert sc.pantograph.static_force_N == paper.pantograph.static_force_N
    # --set follows the same rule
    sc2 = apply_overrides(paper, {"pantograph.fmu": "builtin:Panto2Mass_C"})
    assert sc2.pantograph.parameters == {} and sc2.pantograph.mapping == FmuMapping()
    # naming the same FMU again keeps them
    same = apply_overrides(paper, {"pantograph.fmu": paper.pantograph.fmu})
    assert same.pantograph.parameters == paper.pantograph.parameters


def test_without_extends_keys_with_no_physical_default_are_required(tmp_path):
    """The issue's case: a file with only the old required keys ran with the paper's
    pantograph, arm stiffness and window. Now each such key is named."""
    d = tomllib.loads(PAPER.read_text())
    for sec, key in [("catenary", "n_spans"), ("catenary", "stagger_m"),
                     ("catenary", "registration_arm_stiffness_N_m"),
                     ("catenary", "messenger_support_stiffness_N_m"),
                     ("catenary", "presag_design_m"), ("catenary", "dropper_weight_N"),
                     ("simulation", "speed_kmh"), ("simulation", "eval_first_span"),
                     ("pantograph", "fmu"), ("pantograph", "static_force_N")]:
        del d[sec][key]
    del d["contact"]  # a whole section: its required key is still named
    for sec, key in [("catenary", "gravity_m_s2"), ("catenary", "element_length_m"),
                     ("simulation", "time_step_s"), ("simulation", "settle_s")]:
        del d[sec][key]  # physical constants and numerical settings may default
    del d["output"]
    with pytest.raises(InputError) as ei:
        parse_scenario(d, "scratch.toml")
    p = ei.value.problems
    missing = sorted(m.split(": ")[1] for m in p if "required key is missing" in m)
    assert missing == sorted(["catenary.n_spans", "catenary.stagger_m",
                              "catenary.registration_arm_stiffness_N_m",
                              "catenary.messenger_support_stiffness_N_m",
                              "catenary.presag_design_m", "catenary.dropper_weight_N",
                              "simulation.speed_kmh", "simulation.eval_first_span",
                              "pantograph.fmu", "pantograph.static_force_N",
                              "contact.collector_half_width_m"]), p
    # the dataclasses stay usable from code: these keys have defaults there
    assert replace(load_scenario(), name="x").catenary.n_spans == 10


def test_shipped_paper_is_complete_without_extends():
    data = tomllib.loads(PAPER.read_text())
    assert "extends" not in data
    assert parse_scenario(data, str(PAPER)) == load_scenario(PAPER)


# --------------------------------------------------------------------------- item 2

def test_shipped_scenarios_extend_the_paper_and_give_only_what_differs():
    paper = load_scenario()
    for name in ("vendor_c3dof", "two_mass"):
        f = ROOT / "scenarios" / f"{name}.toml"
        data = tomllib.loads(f.read_text())
        assert data["extends"] == "paper"
        assert set(data) <= {"extends", "name", "description", "pantograph"}, name
        sc = load_scenario(f)
        assert sc.catenary == paper.catenary and sc.simulation == paper.simulation
        assert sc.contact == paper.contact and sc.output == paper.output
        assert sc.name == name
    # the packaged built-ins are plain files (a checkout without symlinks loads them), kept
    # byte-identical to the copies users read under scenarios/
    for builtin in (ROOT / "orchestrator" / "scenario" / "builtin").glob("*.toml"):
        assert not builtin.is_symlink(), builtin
        assert builtin.read_bytes() == (ROOT / "scenarios" / builtin.name).read_bytes(), builtin


# --------------------------------------------------------------------------- item 3

def test_bending_stiffness_alone_is_enough(tmp_path):
    d = tomllib.loads(PAPER.read_text())
    for w, ei in (("messenger", 131.7), ("contact_wire", 195.0)):
        wire = d["catenary"][w]
        del wire["area_mm2"], wire["youngs_modulus_GPa"]
        wire["bending_stiffness_N_m2"] = ei
    sc = parse_scenario(d, "ei.toml")
    assert sc.catenary.messenger.bending_stiffness == 131.7
    assert sc.catenary.contact_wire.bending_stiffness == 195.0
    del d["catenary"]["messenger"]["bending_stiffness_N_m2"]
    with pytest.raises(InputError) as ei:
        parse_scenario(d, "ei.toml")
    text = "\n".join(ei.value.problems)
    assert "catenary.messenger.area_mm2: required key is missing (or " \
        "bending_stiffness_N_m2)" in text
    assert "catenary.messenger.youngs_modulus_GPa: required key is missing" in text
    assert "contact_wire" not in text
    # given as zero, the cross check names the wire
    d["catenary"]["messenger"].update(area_mm2=0.0, youngs_modulus_GPa=110.0)
    with pytest.raises(InputError, match="catenary.messenger: the bending stiffness is "
                       "unknown"):
        parse_scenario(d, "ei.toml")


# --------------------------------------------------------------------------- item 6: --set

def test_every_scenario_command_takes_set():
    from orchestrator.cli.app import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    with_scenario = []
    for name, p in sub.choices.items():
        dests = {a.dest for a in p._actions}
        if "scenario" in dests:
            with_scenario.append(name)
            assert "set_values" in dests, f"pcsim {name} takes a scenario but not --set"
    assert {"run", "sweep", "static", "droppers", "wave-speed", "receptance",
            "coupling-study"} <= set(with_scenario)


def test_set_end_to_end_recorded_in_the_manifest(run_cli, tmp_path):
    """--set through `pcsim run` on a file that extends the paper: the manifest lists the
    overrides against the resolved file, and its scenario copy stands alone."""
    f = write(tmp_path / "tiny.toml", 'extends = "paper"\n[catenary]\nn_spans = 4\n'
              "element_length_m = 0.25\n[simulation]\nsettle_s = 0.05\nramp_s = 0.05\n"
              "start_position_m = 45.0\neval_first_span = 2\neval_last_span = 2\n"
              "[output]\nplots = false\n")
    code, out, err = run_cli("run", f, "--reference", "--out", tmp_path / "runs", "--json",
                             "--set", "simulation.speed_kmh=250",
                             "--set", "catenary.contact_wire.tension_N=21000",
                             "--set", "pantograph.parameters.m1=6.5")
    assert code == 0, err
    run_dir = Path(json.loads(out)["run_dir"])
    man = json.loads((run_dir / "manifest.json").read_text())
    assert man["scenario"]["overrides"] == {"simulation.speed_kmh": 250.0,
                                            "catenary.contact_wire.tension_N": 21000.0,
                                            "pantograph.parameters.m1": 6.5}
    copy = run_dir / "scenario.toml"
    text = copy.read_text()
    assert "extends" not in tomllib.loads(text) and "tiny.toml extends builtin:paper" in text
    assert load_scenario(copy).catenary == load_scenario(f).catenary  # stands alone
    # the copy and the recorded overrides reproduce the run's scenario without the files
    ov = man["scenario"]["overrides"]
    again, ran = apply_overrides(load_scenario(copy), ov), apply_overrides(load_scenario(f), ov)
    assert replace(again, source="") == replace(ran, source="")
    # a bad --set is a clean error naming it, before any run folder is made
    code, _, err = run_cli("run", f, "--reference", "--out", tmp_path / "bad", "--set",
                           "simulation.speed_kmh=fast")
    assert code == 2 and "--set simulation.speed_kmh=fast: expected a number" in err
    assert "Traceback" not in err and not (tmp_path / "bad").exists()


def test_resolved_text_round_trips():
    sc = load_scenario(ROOT / "scenarios" / "two_mass.toml")
    assert "# Resolved by pcsim" in scenario_text(sc)
    table = tomllib.loads(toml_text(scenario_table(sc)))
    assert parse_scenario(table, sc.source) == sc
    assert scenario_text(load_scenario()) == PAPER.read_text()  # no extends: the file itself


# --------------------------------------------------------------------------- item 7

def test_builtin_fmus_go_to_the_user_cache_unless_inside_the_checkout(tmp_path, monkeypatch):
    from orchestrator.fmi.builtin import ensure_builtin
    from pantograph_fmu import build

    monkeypatch.delenv(build.FMU_DIR_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)  # a user running pcsim from their own folder
    assert build.builtin_fmu_dir() == tmp_path / "cache" / "pcsim" / "fmus"
    checkout_fmus = ROOT / "fmus"
    before = sorted(checkout_fmus.iterdir()) if checkout_fmus.is_dir() else []
    mtimes = [p.stat().st_mtime_ns for p in before]
    path = ensure_builtin("Panto2Mass_C")
    assert path.parent == tmp_path / "cache" / "pcsim" / "fmus" and path.is_file()
    after = sorted(checkout_fmus.iterdir()) if checkout_fmus.is_dir() else []
    assert after == before and [p.stat().st_mtime_ns for p in after] == mtimes
    monkeypatch.setenv(build.FMU_DIR_ENV, str(tmp_path / "mine"))  # the override wins
    assert build.builtin_fmu_path() == tmp_path / "mine" / build.FMU_NAME
    monkeypatch.delenv(build.FMU_DIR_ENV)
    monkeypatch.chdir(ROOT)  # a developer inside the checkout: its fmus/, on purpose
    assert build.builtin_fmu_dir() == ROOT / "fmus"


# ------------------------------------------------------------------ files that are not text

@pytest.mark.parametrize("content, msg", [
    (b"\x7fELF\x02\x01\x01\x00\x00\x00", "is a binary file, not a TOML text file"),
    ("name = 'Stra\u00dfe'\n".encode("latin-1"), "is not UTF-8 text (byte 0xdf at line 1)"),
    (b"[catenary]\ndropper_x_m = [4.5, nan, 18.0]\n",
     "catenary.dropper_x_m: expected an array of finite numbers, got nan at index 1"),
    (b"[catenary]\ndropper_x_m = [4.5, inf]\n", "got inf at index 1"),
    (b"[pantograph.parameters]\nm1 = -inf\n", "pantograph.parameters.m1: expected a finite"),
    (b"[catenary]\nspan_m = 1" + b"0" * 400 + b"\n", "catenary.span_m: expected a number"),
    (b"[catenary]\nn_spans = 99999999999999999999\n", "catenary.n_spans: integer"),
    (b'[pantograph]\nfmu = "a\\u0000b"\n', "pantograph.fmu: contains a NUL character"),
    (b"a = " + b"[" * 5000 + b"]" * 5000 + b"\n", "not valid TOML"),
])
def test_non_text_and_non_finite_files_are_one_line_errors(run_cli, tmp_path, content, msg):
    f = tmp_path / "bad.toml"
    f.write_bytes(content if b"[" * 50 in content or content[:4] == b"\x7fELF"
                  or b"\xdf" in content else b'extends = "paper"\n' + content)
    code, out, err = run_cli("static", f, "--json")
    assert code == 2 and out == "" and "Traceback" not in err
    assert msg in err, err
    assert all(line.startswith("pcsim: error: ") for line in err.splitlines())


def test_byte_order_mark_is_accepted(tmp_path):
    f = tmp_path / "bom.toml"
    f.write_bytes(b"\xef\xbb\xbf" + b'extends = "paper"\n')
    assert load_scenario(f).catenary == load_scenario().catenary


def test_scenario_show_prints_a_file_that_stands_alone(run_cli, tmp_path):
    code, out, err = run_cli("scenario-show", ROOT / "scenarios" / "vendor_c3dof.toml",
                             "--set", "simulation.speed_kmh=320")
    assert code == 0, err
    assert out.startswith("# ") and "extends builtin:paper.toml" in out.splitlines()[0]
    f = write(tmp_path / "shown.toml", out)
    sc = load_scenario(f)
    assert sc.simulation.speed_kmh == 320.0 and sc.extends_chain == ()
    assert sc.pantograph == load_scenario(ROOT / "scenarios" / "vendor_c3dof.toml").pantograph


def test_readme_scenario_example_loads(tmp_path):
    import re

    block = re.search(r"```toml\n(.*?)```", (ROOT / "README.md").read_text(), re.S).group(1)
    sc = load_scenario(write(tmp_path / "example.toml", block))
    assert sc.catenary.span_m == 60.0 and sc.catenary.n_droppers == 9


# ------------------------------------------------------------ special files, deep and wide files
@pytest.mark.parametrize("kind", ["dev_zero", "fifo", "folder", "big"])
@pytest.mark.parametrize("via", ["argument", "extends"])
def test_special_and_oversized_files_are_refused_before_reading(run_cli, tmp_path, kind, via):
    """/dev/zero would be read until the memory runs out and a FIFO with no writer blocks
    for ever: both, a folder and a file over 10 MiB are refused from their stat, naming the
    file, whether given on the command line or as extends."""
    import os

    target = {"dev_zero": Path("/dev/zero"), "fifo": tmp_path / "pipe",
              "folder": tmp_path / "adir", "big": tmp_path / "big.toml"}[kind]
    if kind == "fifo":
        os.mkfifo(target)
    elif kind == "folder":
        target.mkdir()
    elif kind == "big":
        target.write_text("# a comment line\n" * 700_000)  # 11.9 MB of valid TOML
    arg = target if via == "argument" else write(tmp_path / "s.toml",
                                                 f'extends = "{target}"\n')
    code, out, err = run_cli("scenario-show", arg)
    assert code == 2 and out == "" and "Traceback" not in err
    (line,) = err.splitlines()
    word = {"dev_zero": "is a device", "fifo": "is a named pipe", "folder": "is a folder",
            "big": "bytes, more than a scenario file can have"}[kind]
    assert word in line and str(target) in line, line
    if via == "extends":
        assert line.startswith(f"pcsim: error: {arg}: extends: ")


def test_a_long_extends_chain_is_refused_with_a_clear_message(tmp_path):
    """2 000 files extending each other were a RecursionError; 50 are allowed."""
    n = 2000
    for i in range(n):
        write(tmp_path / f"c{i}.toml", f'extends = "c{i + 1}.toml"\n' if i < n - 1
              else 'extends = "paper"\n')
    (p,) = problems(tmp_path / "c0.toml")
    assert "the chain of extends is longer than 50 files" in p
    assert "c0.toml -> " in p and "c1.toml -> ... -> " in p and p.endswith("shorten it")
    ok = write(tmp_path / "d49.toml", 'extends = "paper"\n')
    for i in range(48, -1, -1):  # 50 files, the last extending the built-in
        ok = write(tmp_path / f"d{i}.toml", f'extends = "d{i + 1}.toml"\n')
    assert len(load_scenario(ok).extends_chain) == 50


def test_a_key_5000_levels_deep_is_refused_in_a_file_and_in_set(run_cli, tmp_path):
    deep = ".".join(["a"] * 5000)
    f = write(tmp_path / "deep.toml", f'extends = "paper"\n{deep} = 1\n')
    code, out, err = run_cli("scenario-show", f)
    assert code == 2 and "Traceback" not in err and len(err.splitlines()) == 1
    assert "key a.a.a.a.a.a... nests more than 20 tables deep" in err and str(f) in err
    code, out, err = run_cli("scenario-show", "--set", f"{deep}=1")
    assert code == 2 and "Traceback" not in err and len(err.splitlines()) == 1
    assert "--set a.a.a.a.a.a...: a dotted key of 5000 parts" in err
    value = "{a=" * 3000 + "1" + "}" * 3000
    code, out, err = run_cli("scenario-show", "--set", f"simulation={value}")
    assert code == 2 and "Traceback" not in err and len(err.splitlines()) == 1
    assert "--set simulation: " in err and "nests too deeply" in err


def _wide(tmp_path, n) -> Path:
    return write(tmp_path / f"wide{n}.toml", 'extends = "paper"\n[simulation]\n'
                 + "".join(f"unknown_{i} = 1\n" for i in range(n)))


def test_20000_unknown_keys_print_the_first_20_and_a_count(run_cli, tmp_path):
    code, out, err = run_cli("scenario-show", _wide(tmp_path, 20_000))
    lines = err.splitlines()
    assert code == 2 and len(lines) == 21 and "Traceback" not in err
    assert all("unknown key" in line for line in lines[:20])
    assert lines[-1] == "pcsim: error: ... and 19980 more problems (20000 in all)"


def test_unknown_keys_are_checked_in_linear_time(tmp_path):
    """8 times the keys: 8 times the time when linear, 64 when quadratic (it was: 2 000
    keys took 1.1 s, 20 000 165 s); the bound 24 leaves room for a noisy machine."""
    import time

    def best(n):
        f = _wide(tmp_path, n)
        out = []
        for _ in range(2):
            t = time.perf_counter()
            (len(problems(f)) == n) or pytest.fail("not one problem per key")
            out.append(time.perf_counter() - t)
        return min(out)

    small, large = best(1000), best(8000)
    assert large / small < 24, (small, large)


@pytest.mark.parametrize("how", ["not_a_folder", "permission"])
def test_a_builtin_fmu_folder_that_cannot_be_written_names_it_and_pcsim_fmu_dir(
        run_cli, tmp_path, monkeypatch, how):
    """A PermissionError traceback before. A path under a regular file fails as
    any user (root included); the permission error is raised on purpose by the FMU's
    writer, as the tests may run as root, for whom a read-only folder is writable."""
    from pantograph_fmu import build, vendor

    if how == "not_a_folder":
        (tmp_path / "a_file").write_text("x")
        folder = tmp_path / "a_file" / "fmus"
    else:
        folder = tmp_path / "ro"

        def refuse(path, *a, **k):
            raise PermissionError(13, "Permission denied", str(path))

        monkeypatch.setattr(vendor.zipfile, "ZipFile", refuse)
    monkeypatch.setenv(build.FMU_DIR_ENV, str(folder))
    code, out, err = run_cli("run", "--fmu", "builtin:Panto2Mass_C", "--out",
                             tmp_path / "run", "--set", "catenary.n_spans=4", "--set",
                             "simulation.eval_first_span=2", "--set",
                             "simulation.eval_last_span=2")
    assert code == 2 and out == "" and "Traceback" not in err
    (line,) = err.splitlines()
    assert f"into its folder {folder} (" in line and "set PCSIM_FMU_DIR to a folder" in line
    assert ("Not a directory" if how == "not_a_folder" else "Permission denied") in line
    assert not (tmp_path / "run").exists()
