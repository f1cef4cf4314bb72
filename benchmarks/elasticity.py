"""Wall time of `pcsim elasticity` on the paper's line: one factorisation and one right-hand
side per position (tension-only statics re-solved only where droppers slacken) against a full
tension-only static solve at every position.

    PYTHONPATH=. python3 benchmarks/elasticity.py
"""

from __future__ import annotations

import time

import numpy as np

from catenary_fe.elasticity import elasticity, positions_in_spans
from catenary_fe.mesh import W_C
from catenary_fe.static import solve_static, static_catenary
from orchestrator.scenario import load_scenario


def main() -> None:
    sc = load_scenario("scenarios/paper.toml")
    cat = sc.catenary
    model, st, _ = static_catenary(cat)
    nodes = positions_in_spans(model, [cat.n_spans // 2], 0.25)
    F = sc.pantograph.static_force_N
    r = elasticity(model, nodes, F, st)
    t0 = time.perf_counter()
    e = np.empty(len(nodes))
    for i, n in enumerate(nodes):
        f = np.zeros(model.n_dof)
        d = model.mesh.dof(n, W_C)
        f[d] = F
        e[i] = (solve_static(model, f_ext=f).u[d] - st.u[d]) / F
    t_full = time.perf_counter() - t0
    print(f"paper, {model.n_dof} DOF, {len(nodes)} positions, F = {F:g} N")
    print(f"  factorised, {int(r.nonlinear.sum())} re-solved: {r.time_s:.2f} s")
    print(f"  full static solve at every position: {t_full:.2f} s")
    print(f"  largest difference {np.max(np.abs(e - r.elasticity_m_N)) * 1e3:.2e} mm/N")


if __name__ == "__main__":
    main()
