"""Build the built-in pantograph FMU (``Pantograph3DOF.fmu``) with PythonFMU, or its FMI 3.0
twin (``Pantograph3DOF_fmi3.fmu``) with pythonfmu3: the same slave logic and model either way.

The build runs PythonFMU's CLI in a subprocess: the builder imports the slave script to read
its variables, and a slave module left in this process's ``sys.modules`` would later shadow
the FMU's own copy when the FMU is loaded here (docs/references/fmi_notes.md, "Slave module
names are global").
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from catenary_fe.errors import ModelError

HERE = Path(__file__).resolve().parent
SLAVE_SCRIPT = HERE / "pcsim_pantograph3dof_slave.py"
SLAVE_SCRIPT3 = HERE / "pcsim_pantograph3dof_slave3.py"  # FMI 3.0, pythonfmu3
SLAVE_CORE = HERE / "slave_core.py"
MODEL_SOURCE = HERE / "model.py"
# The names the model and the slave logic are bundled under inside the FMU: unique, so no
# host module shadows them.
BUNDLED_MODEL_NAME = "pcsim_pantograph3dof_model.py"
BUNDLED_CORE_NAME = "pcsim_pantograph3dof_slavecore.py"
FMU_NAME = "Pantograph3DOF.fmu"
FMU_NAME3 = "Pantograph3DOF_fmi3.fmu"  # the same model, so the same model name inside
FMI_VERSIONS = (2, 3)


def _builder(fmi: int) -> tuple[Path, str, str]:
    """(slave script, builder module, FMU file name) of an FMI version."""
    if fmi not in FMI_VERSIONS:
        raise ModelError(f"FMI version {fmi!r}: the pantograph FMU is built for FMI 2 or 3")
    return (SLAVE_SCRIPT, "pythonfmu", FMU_NAME) if fmi == 2 else \
        (SLAVE_SCRIPT3, "pythonfmu3", FMU_NAME3)


def source_hash(fmi: int = 2) -> str:
    """SHA-256 over everything that goes into the FMU (sources and the builder's version)."""
    import importlib

    script, tool, _ = _builder(fmi)
    h = hashlib.sha256()
    for f in (script, SLAVE_CORE, MODEL_SOURCE):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    h.update(f"{tool} {importlib.import_module(tool).__version__}".encode())
    return h.hexdigest()


def build_fmu(out_dir: Path, fmi: int = 2) -> Path:
    """Build ``Pantograph3DOF.fmu`` (FMI 2.0, pythonfmu) or with ``fmi=3``
    ``Pantograph3DOF_fmi3.fmu`` (FMI 3.0, pythonfmu3) into ``out_dir`` (created if needed).

    The FMU declares ``canGetAndSetFMUstate`` and ``canSerializeFMUstate`` and bundles the
    model and slave-logic modules, so it needs only NumPy and SciPy from the loading Python.

    Returns
    -------
    pathlib.Path
        The FMU file. A stamp ``<FMU file>.sha256`` next to it records the source hash.

    Raises
    ------
    ModelError
        If PythonFMU (pythonfmu3) fails (its output is in the message).
    """
    slave, tool, fmu_name = _builder(fmi)
    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    digest = source_hash(fmi)
    with tempfile.TemporaryDirectory(prefix="pcsim_fmu_") as tmp:
        stage = Path(tmp)
        script = stage / slave.name
        shutil.copy2(slave, script)
        shutil.copy2(MODEL_SOURCE, stage / BUNDLED_MODEL_NAME)
        shutil.copy2(SLAVE_CORE, stage / BUNDLED_CORE_NAME)
        dest = stage / "out"
        dest.mkdir()
        cmd = [sys.executable, "-m", tool, "build", "-f", str(script), "-d", str(dest),
               "--handle-state", "--serialize-state", str(stage / BUNDLED_MODEL_NAME),
               str(stage / BUNDLED_CORE_NAME)]
        # Run from the staging folder with a clean PYTHONPATH so that the builder imports the
        # staged copies, not whatever a source checkout would put first.
        env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
        res = subprocess.run(cmd, cwd=stage, env=env, capture_output=True, text=True)
        built = dest / FMU_NAME
        if res.returncode != 0 or not built.exists():
            raise ModelError(f"{tool} build failed (exit {res.returncode}):\n"
                             f"{res.stdout}{res.stderr}")
        target = out_dir / fmu_name
        shutil.move(str(built), target)
    (out_dir / (fmu_name + ".sha256")).write_text(digest + "\n")
    return target


FMU_DIR_ENV = "PCSIM_FMU_DIR"


def _source_checkout_root() -> Path | None:
    root = HERE.parent
    return root if (root / "pyproject.toml").is_file() and (root / "orchestrator").is_dir() \
        else None


def builtin_fmu_dir() -> Path:
    """Where built-in FMUs are built and found.

    1. ``$PCSIM_FMU_DIR`` if set;
    2. ``<checkout>/fmus/`` when pcsim runs from a source checkout *and* the working directory
       is inside that checkout (a developer working on it, on purpose);
    3. otherwise the user cache, ``$XDG_CACHE_HOME/pcsim/fmus/`` (default
       ``~/.cache/pcsim/fmus/``), so running from elsewhere never writes into the checkout.
    """
    env = os.environ.get(FMU_DIR_ENV)
    if env:
        return Path(env).expanduser()
    root = _source_checkout_root()
    if root is not None:
        try:
            Path.cwd().resolve().relative_to(root.resolve())
            return root / "fmus"
        except (ValueError, OSError):  # cwd elsewhere (or gone)
            pass
    cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(cache).expanduser() / "pcsim" / "fmus"


def builtin_fmu_path() -> Path:
    """The built-in pythonfmu FMU's file, in :func:`builtin_fmu_dir`."""
    return builtin_fmu_dir() / FMU_NAME


def is_up_to_date(path: Path) -> bool:
    """True if ``path`` exists and its stamp matches the current sources."""
    stamp = path.with_name(path.name + ".sha256")
    digest = source_hash(3 if path.name == FMU_NAME3 else 2)
    return path.is_file() and stamp.is_file() and stamp.read_text().strip() == digest


def ensure_builtin_fmu() -> Path:
    """The built-in FMU, (re)built when missing or when its sources changed."""
    path = builtin_fmu_path()
    if not is_up_to_date(path):
        build_fmu(path.parent)
    return path
