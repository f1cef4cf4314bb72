"""Build the fault-injection FMUs of ``tests/test_faults*.py`` into a folder.

C FMUs: ``panto_fault.c`` includes the project's own ``pantograph_fmu/c/panto_fmu.c``
(unchanged, with the ``panto_model.h`` it includes) with the description and header that
:mod:`pantograph_fmu.vendor` generates for ``c3dof``, so until the fault strikes the FMU is
``Panto3DOF_C`` exactly.

pythonfmu FMUs: ``pythonfmu_fault_slave.py`` subclasses our real slave, bundled with it.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]

#: C fault name -> FAULT_KIND code in panto_fault.c
C_FAULTS = {"error": 1, "discard": 2, "nan": 3, "inf": 4, "abort": 5, "segv": 6, "hang": 7,
            "fatal": 8}
PY_FAULTS = ("raise", "discard", "nan", "inf", "slow")


def build_c_fault_fmu(fault: str, out_dir: Path, after_steps: int = 200) -> Path:
    """``fault_<fault>_c.fmu``: Panto3DOF_C with ``fault`` from doStep ``after_steps + 1``."""
    from pantograph_fmu import vendor

    kind = "c3dof"
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    model_id = vendor.kind_info(kind).model_name
    guid = "{00000000-fa17-4000-8000-%012d}" % (C_FAULTS[fault] * 10**6 + after_steps)
    xml = vendor.model_description_xml(kind, guid).replace(
        f'modelName="{model_id}"', f'modelName="{model_id}_fault_{fault}"')
    with tempfile.TemporaryDirectory(prefix="pcsim_faultfmu_") as tmp:
        src = Path(tmp)
        shutil.copy2(vendor.C_SOURCE, src / "panto_fmu.c")
        shutil.copy2(vendor.C_MODEL, src / vendor.C_MODEL.name)
        shutil.copy2(HERE / "panto_fault.c", src / "panto_fault.c")
        (src / "panto_config.h").write_text(vendor.config_header(kind, guid))
        so = src / f"{model_id}.so"
        cmd = [os.environ.get("CC", "gcc"), "-shared", "-fPIC", "-O1", "-std=c99", "-Wall",
               "-fvisibility=hidden", f"-I{vendor.fmi2_include_dir()}", f"-I{src}",
               f"-DFAULT_KIND={C_FAULTS[fault]}", f"-DFAULT_AFTER_STEPS={after_steps}",
               str(src / "panto_fault.c"), "-o", str(so), "-lm"]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)}\n{res.stderr}")
        fmu = out_dir / f"fault_{fault}_c.fmu"
        with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("modelDescription.xml", xml)
            zf.write(so, f"binaries/linux64/{model_id}.so")
    return fmu


def build_py_fault_fmu(fault: str, out_dir: Path, after_steps: int = 200) -> Path:
    """``PcsimFault_<fault>.fmu``: our pythonfmu pantograph with ``fault`` after
    ``after_steps`` steps."""
    if fault not in PY_FAULTS:
        raise ValueError(fault)
    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    cls = f"PcsimFault_{fault}"
    text = (HERE / "pythonfmu_fault_slave.py").read_text()
    for old, new in (('FAULT = "raise"', f'FAULT = "{fault}"'),
                     ("AFTER_STEPS = 200", f"AFTER_STEPS = {after_steps}"),
                     ("class PcsimFaultPantograph(", f"class {cls}(")):
        assert old in text, old
        text = text.replace(old, new)
    with tempfile.TemporaryDirectory(prefix="pcsim_faultpy_") as tmp:
        stage = Path(tmp)
        script = stage / f"pcsim_fault_{fault}.py"
        script.write_text(text)
        pkg = ROOT / "pantograph_fmu"
        shutil.copy2(pkg / "pcsim_pantograph3dof_slave.py", stage)
        shutil.copy2(pkg / "model.py", stage / "pcsim_pantograph3dof_model.py")
        shutil.copy2(pkg / "slave_core.py", stage / "pcsim_pantograph3dof_slavecore.py")
        dest = stage / "out"
        # a subprocess, as pantograph_fmu/build.py does: the builder imports the slave
        cmd = [sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", str(dest),
               "--handle-state", "--serialize-state", str(stage / "pcsim_pantograph3dof_slave.py"),
               str(stage / "pcsim_pantograph3dof_model.py"),
               str(stage / "pcsim_pantograph3dof_slavecore.py")]
        env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
        res = subprocess.run(cmd, cwd=stage, env=env, capture_output=True, text=True)
        built = dest / f"{cls}.fmu"
        if res.returncode != 0 or not built.exists():
            raise RuntimeError(f"pythonfmu build failed:\n{res.stdout}{res.stderr}")
        target = out_dir / built.name
        shutil.move(str(built), target)
    return target
