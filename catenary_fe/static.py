"""Static equilibrium under gravity with tension-only droppers (active-set iteration).

Each iteration solves the linear system with the current set of taut droppers by a banded
Cholesky factorisation, then updates the set from the sign of every dropper's stretch;
it stops when no dropper changes state (a few iterations at most here).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from .design import design_droppers, span_designs
from .errors import InputError, ModelError
from .mesh import W_C
from .model import CatenaryModel, build_model, dropper_stiffness, to_banded_upper
from .params import CatenaryParams


@dataclass(frozen=True)
class StaticState:
    u: np.ndarray  # displacements and rotations (m, rad)
    active: np.ndarray  # bool, taut droppers
    iterations: int
    dropper_force_N: np.ndarray


def stiffness_with(model: CatenaryModel, active: np.ndarray) -> sp.csr_matrix:
    """Stiffness with only the ``active`` droppers."""
    off = ~np.asarray(active, dtype=bool)
    if not off.any():
        return model.K
    slack = dropper_stiffness(model.dropper_m_dof[off], model.dropper_c_dof[off],
                              model.dropper_stiffness_N_m, model.n_dof)
    return (model.K - slack).tocsr()


def solve_static(model: CatenaryModel, f_ext: np.ndarray | None = None,
                 extra_stiffness: sp.spmatrix | None = None, max_iter: int = 100,
                 initial_active: np.ndarray | None = None) -> StaticState:
    """Static equilibrium under gravity plus ``f_ext`` (N), optional added stiffness; the
    active-set iteration starts from ``initial_active`` (default: every dropper taut)."""
    active = (np.ones(model.n_droppers, dtype=bool) if initial_active is None
              else np.array(initial_active, dtype=bool))
    f0 = model.f_gravity if f_ext is None else model.f_gravity + f_ext
    for it in range(1, max_iter + 1):
        K = stiffness_with(model, active)
        if extra_stiffness is not None:
            K = K + extra_stiffness
        try:
            cb = sla.cholesky_banded(to_banded_upper(K, model.half_bandwidth))
        except np.linalg.LinAlgError as exc:
            raise ModelError(f"static stiffness matrix is not positive definite ({exc}); "
                             "check the support and dropper stiffnesses") from None
        u = sla.cho_solve_banded((cb, False), f0 + model.dropper_preload(active))
        new = model.dropper_stretch(u) > 0.0
        if np.array_equal(new, active):
            return StaticState(u=u, active=active, iterations=it,
                               dropper_force_N=model.dropper_force(u))
        active = new
    raise ModelError(f"static dropper active set did not settle in {max_iter} iterations")


def span_presag(model: CatenaryModel, u: np.ndarray, span: int) -> dict:
    """Presag of the contact wire in one span (0-based), two ways.

    ``presag_max_m``: the largest depth of the wire at the droppers below the chord through
    its heights at the first and last droppers; this is how the design defines d_i
    (d_1 = d_n = 0), so it compares with the design's d_i. ``presag_span_max_m``: the same
    depth over every node between the first and last droppers, which adds the wire's own
    sag between two droppers (about w*a^2/(8*T)).
    """
    mesh = model.mesh
    nodes = mesh.dropper_nodes[(mesh.dropper_span == span) & model.main_droppers()]
    n1, nn = nodes[0], nodes[-1]
    x = np.arange(n1, nn + 1) * mesh.element_length_m
    z = u[mesh.dof(np.arange(n1, nn + 1), W_C)]
    chord = z[0] + (z[-1] - z[0]) * (x - x[0]) / max(x[-1] - x[0], 1e-300)
    depth = chord - z
    at_d = depth[nodes - n1]
    k = int(np.argmax(depth))
    return {"presag_max_m": float(np.max(at_d)),
            "presag_at_droppers_m": at_d.tolist(),
            "presag_span_max_m": float(depth[k]), "x_at_span_max_m": float(x[k]),
            "contact_wire_at_droppers_m": u[mesh.dof(nodes, W_C)].tolist(),
            "contact_wire_at_support_m": float(u[mesh.dof(mesh.support_nodes[span], W_C)])}


def corrected_dropper_lengths(cat: CatenaryParams, mode: str | None = None, *,
                              tol_m: float = 1e-7, max_iter: int = 30
                              ) -> tuple[np.ndarray, dict]:
    """Dropper lengths of one span for ``mode`` ('none', 'stretch', 'iterate').

    'stretch' shortens each dropper by its static stretch F_i/k_d under the design load.
    'iterate' then corrects every length by the FE error of the contact-wire height at its
    dropper in the middle span (target: -d_i), until the largest error is below ``tol_m``.
    """
    mode = mode or cat.dropper_length_correction
    if cat.spans and not cat.uniform and mode == "iterate":
        raise InputError("catenary.dropper_length_correction: 'iterate' corrects one span's "
                         "lengths against the middle span and is not supported yet on a line "
                         "of different spans (catenary.spans); use 'none' or 'stretch'")
    if cat.spans and cat.stitch is not None and mode == "iterate":
        raise InputError("catenary.dropper_length_correction: 'iterate' corrects one span's "
                         "lengths against the middle span and is not supported yet on a "
                         "stitched line given span by span (catenary.spans with "
                         "catenary.stitch); use 'none' or 'stretch'")
    if cat.spans and (not cat.uniform or cat.stitch is not None):
        # every span its own design (a stitched span with its neighbours' stitch wires),
        # every dropper's length
        designs = span_designs(cat)
        kd = cat.dropper_stiffness_N_m
        return (np.concatenate([d.length_m - (d.load_N / kd if mode == "stretch" else 0.0)
                                for d in designs]), {"mode": mode, "iterations": 0})
    design = design_droppers(cat)
    lengths = design.length_m.copy()
    info = {"mode": mode, "iterations": 0}
    if mode == "none":
        return lengths, info
    lengths -= design.load_N / cat.dropper_stiffness_N_m
    if mode == "stretch":
        return lengths, info
    mid = cat.n_spans // 2
    for it in range(1, max_iter + 1):
        model = build_model(cat, lengths)
        st = solve_static(model)
        nodes = model.mesh.dropper_nodes[model.mesh.dropper_span == mid]
        z = st.u[model.mesh.dof(nodes, W_C)]
        err = z + design.presag_m  # >0: wire too high, dropper must lengthen
        info["iterations"] = it
        info["max_height_error_m"] = float(np.max(np.abs(err)))
        if np.max(np.abs(err)) < tol_m:
            break
        lengths += err
    return lengths, info


def static_catenary(cat: CatenaryParams) -> tuple[CatenaryModel, StaticState, dict]:
    """Model with the scenario's dropper lengths and its static equilibrium."""
    lengths, info = corrected_dropper_lengths(cat)
    model = build_model(cat, lengths)
    return model, solve_static(model), info
