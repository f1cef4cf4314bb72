"""How long checking a scenario with N unknown keys takes (it should grow linearly in N).

    PYTHONPATH=. python3 benchmarks/scenario_width.py [N ...]

Prints, for each N, the seconds to load a file extending the paper with N unknown keys in
[simulation] (each one a problem with its suggestion) and the seconds per key."""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from catenary_fe.errors import InputError
from orchestrator.scenario import load_scenario


def main(sizes: list[int]) -> None:
    with tempfile.TemporaryDirectory() as d:
        for n in sizes:
            f = Path(d) / f"wide{n}.toml"
            f.write_text('extends = "paper"\n[simulation]\n'
                         + "".join(f"unknown_{i} = 1\n" for i in range(n)))
            t = time.perf_counter()
            try:
                load_scenario(f)
            except InputError as exc:
                assert len(exc.problems) == n
            dt = time.perf_counter() - t
            print(f"{n:7d} unknown keys: {dt:8.2f} s  ({dt / n * 1e6:7.1f} us per key)")


if __name__ == "__main__":
    main([int(a) for a in sys.argv[1:]] or [1000, 2000, 4000, 8000, 20000])
