"""What a short run costs beside its step: the low-pass without SciPy's signal module (the
same result to the bit), and a run's import path without the modules it does not use."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from catenary_fe.errors import InputError
from orchestrator.results.butterworth import butter_sos, padding, sosfiltfilt
from orchestrator.results.stats import lowpass_zero_phase

ROOT = Path(__file__).resolve().parents[1]


def _fresh_python(code: str) -> subprocess.CompletedProcess:
    """``code`` run in a fresh interpreter on the repository (as a `pcsim` process starts),
    checked to exit 0."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       cwd=ROOT, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    return p


@pytest.mark.parametrize("order", [1, 2, 3, 4, 5, 8])
def test_sections_and_filter_equal_scipys_to_the_bit(order):
    """SciPy's butter and sosfiltfilt are the reference the restatement must match exactly
    (not to a tolerance): every statistic of a run rests on them."""
    signal = pytest.importorskip("scipy.signal")
    rng = np.random.default_rng(order)
    for fs in (1000.0, 2000.0, 4000.0, 1234.5, 200.0):
        for fc in (20.0, 0.5, 7.3, 0.3 * fs, 0.499 * fs):
            ref = signal.butter(order, fc, btype="low", output="sos", fs=fs)
            sos = butter_sos(order, fc, fs)
            assert np.array_equal(sos, ref), (order, fs, fc)
            for x in (150.0 + 40.0 * rng.standard_normal(257 + order),
                      np.cumsum(rng.standard_normal(3001)),
                      np.r_[np.zeros(100), np.ones(200)]):
                assert np.array_equal(sosfiltfilt(sos, x), signal.sosfiltfilt(ref, x))


def test_lowpass_of_rows_is_each_rows_own():
    rng = np.random.default_rng(7)
    y = rng.standard_normal((3, 2, 400))
    out = lowpass_zero_phase(y, 1000.0, 20.0)
    assert out.shape == y.shape
    for i in range(3):
        for j in range(2):
            assert np.array_equal(out[i, j], lowpass_zero_phase(y[i, j], 1000.0, 20.0))


def test_padding_is_scipys_default_padlen():
    # 3 * (2 * sections + 1), less the vanishing taps of an odd order's first-order section
    assert padding(butter_sos(4, 20.0, 1000.0)) == 3 * 5
    assert padding(butter_sos(3, 20.0, 1000.0)) == 3 * (5 - 1)


def test_lowpass_order_must_be_a_whole_number():
    with pytest.raises(InputError, match="order must be an integer"):
        lowpass_zero_phase(np.zeros(500), 1000.0, 20.0, order=2.5)


def test_butter_sos_is_cached_read_only():
    sos = butter_sos(4, 20.0, 1000.0)
    assert butter_sos(4, 20.0, 1000.0) is sos
    with pytest.raises(ValueError):
        sos[0, 0] = 1.0


def test_a_runs_path_imports_no_plotting_signal_or_optimize_module():
    """`pcsim run` with output.plots = false needs neither matplotlib nor SciPy's signal
    and optimize modules (about 1.5 s of imports together): the statistics' filter and the
    FMU's model are imported and used, and none of the three is loaded."""
    code = (
        "import sys, numpy as np\n"
        "import orchestrator.cli.app, orchestrator.run, orchestrator.results.summary\n"
        "import orchestrator.coupling.pantographs, pantograph_fmu.model\n"
        "from orchestrator.results.stats import contact_statistics\n"
        "t = np.arange(2000) / 1000.0\n"
        "s = contact_statistics(t, 80.0 * t, 150 + 30 * np.sin(40 * t), (20.0, 140.0), 20.0)\n"
        "assert s['std_N'] > 0\n"
        "bad = [m for m in ('matplotlib', 'scipy.signal', 'scipy.optimize', 'dask')\n"
        "       if m in sys.modules]\n"
        "print('LOADED', bad)\n")
    p = _fresh_python(code)
    assert "LOADED []" in p.stdout, p.stdout


def test_band_members_draw_no_plots(paper_scenario):
    """The band's members are internal re-simulations: the band plot shows them, so none
    of them draws the run's three PNGs, whatever the scenario's output.plots says."""
    from orchestrator.scenario import apply_overrides
    from orchestrator.workflows.sweep.band import member_scenarios

    sc = apply_overrides(paper_scenario, {"band.members": 3, "output.plots": True})
    ms = member_scenarios(sc, 305.0)
    assert sc.output.plots and len(ms) == 3
    assert [m.output.plots for m in ms] == [False] * 3
    assert [m.name for m in ms] == [f"{sc.name}_m0{i}" for i in (1, 2, 3)]


def test_the_calibrations_simulator_draws_no_plots():
    """The calibration re-simulates through run_cosim, never execute_run (which writes a
    run folder and its plots): its module does not reach the plotting module."""
    import orchestrator.workflows.calibration.simulate as simulate

    src = Path(simulate.__file__).read_text()
    assert "execute_run" not in src and "write_plots" not in src and "run_cosim" in src


def test_the_command_line_freezes_its_objects_before_exit_and_a_caller_keeps_its_own():
    """`pcsim` as the process's command line (argv None) leaves its objects to the exit,
    frozen so that the interpreter's last collection skips them; a caller that passes argv
    (a test, a script) keeps an ordinary collector."""
    code = ("import gc, io, sys, contextlib\n"
            "from orchestrator.cli.app import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    rc = main(['scenario-show'])\n"
            "    print(rc, gc.get_freeze_count(), file=sys.stderr)\n"
            "    sys.argv[1:] = ['scenario-show']\n"
            "    rc = main()\n"
            "print(rc, gc.get_freeze_count() > 0, file=sys.stderr)\n")
    p = _fresh_python(code)
    assert p.stderr.split("\n")[-3:-1] == ["0 0", "0 True"], p.stderr[-2000:]


def test_envelope_keeps_every_runs_extremes_and_leaves_short_lines_alone():
    from orchestrator.results.plots import envelope

    x = np.linspace(0.0, 400.0, 5531)
    y = np.sin(x)
    assert all(a is b for a, b in zip(envelope(x, y), (x, y)))  # the paper's runs: whole
    rng = np.random.default_rng(3)
    n, bins = 40_003, 100
    x = np.cumsum(rng.random(n))
    y = rng.standard_normal(n)
    y[12_345] = np.nan
    xs, ys = envelope(x, y, bins=bins)
    assert len(ys) <= 2 * (bins + 1) + 2 and np.all(np.diff(xs) > 0)  # thinned, in order
    assert xs[0] == x[0] and xs[-1] == x[-1] and np.isnan(ys).sum() == 1
    k = -(-n // bins)
    for i in range(0, n, k):  # each run's largest and smallest value are drawn, where they are
        seg, xseg = y[i:i + k], x[i:i + k]
        if np.isnan(seg).any():
            continue
        for j in (np.argmax(seg), np.argmin(seg)):
            assert xseg[j] in xs and ys[np.searchsorted(xs, xseg[j])] == seg[j]
