"""`pcsim validate`: built-in validation cases, their acceptance ranges and one table.

- :mod:`.ranges`: the EN 50318:2002 acceptance ranges and the paper's reference figures with
  their tolerances (one place; the tests import them from here);
- :mod:`.cases`: what each case runs (``en50318-2002``, ``paper``) and how its results become
  rows of the table;
- :mod:`.parallel`: the ONE function through which a case's independent runs go
  (:func:`~.parallel.map_tasks`; a process pool today, the seam for Dask);
- :mod:`.table`: rows -> in range or by how much outside, Markdown, JSON and a PNG.
"""

import os

# As in orchestrator/cli.py: the stepper's BLAS work is on vectors, where OpenBLAS threads only
# contend (and a worker forked from this process inherits the setting). Before NumPy loads.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from orchestrator.workflows.validation.cases import CASES, run_cases  # noqa: E402, F401
