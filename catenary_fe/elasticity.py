"""Static elasticity of the catenary: uplift of the contact wire per unit upward point force.

At each position the contact wire is pushed up by a point force F on its vertical DOF and the
static uplift there (loaded state minus the gravity state) is divided by F. The droppers are
tension-only, so the answer depends on F: a force larger than the loads of the droppers near
it slackens them and the wire lifts off the messenger locally.

The cost: the stiffness of the gravity state's active set is factorised once (banded
Cholesky) and every position is one more right-hand side; only where that linear answer
would leave a dropper in compression (its stretch <= 0) is the tension-only statics solved
again (the active-set iteration of :func:`catenary_fe.static.solve_static`, from the gravity
state's set).

On a line with an overlap (catenary_fe/overlap.py) the force is applied as the pan head
applies it in the dynamic run (catenary_fe/dynamic.py, ``Stepper._expand_heads``): a rigid
head under every contact wire present at the position, pushing on each wire it touches, each
contact one-sided. Statically: the head comes up from below and first meets the lowest wire
(its gravity height, reference rise included, is the head's height at zero force); under the
force F it stands at the height z_h where the wires it touches are, F_A + F_B = F with
F_A, F_B >= 0, and a wire it does not touch is at or above z_h. The elasticity is the head's
rise per unit force, (z_h - min(z_A0, z_B0))/F; where one wire alone is present or touched it
is that wire's uplift per unit force, as on a single line. The split is linear in the share
on A wherever the droppers stay as under gravity (one more right-hand side per wire); where
it slackens one, the share is found by regula falsi on the height difference of the two
wires, each step a tension-only static solve.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from .errors import InputError, ModelError
from .mesh import W_C
from .model import CatenaryModel, to_banded_upper
from .static import StaticState, solve_static, stiffness_with


@dataclass(frozen=True)
class ElasticityResult:
    x_m: np.ndarray  # positions along the line
    elasticity_m_N: np.ndarray  # uplift per unit force at each position (m/N)
    force_N: float
    span: np.ndarray  # 0-based span of each position (a support belongs to the span after it)
    slack_droppers: np.ndarray  # droppers slack under the force that are taut under gravity
    nonlinear: np.ndarray  # bool: the tension-only statics was re-solved there
    time_s: float  # wall time of the whole computation (factorisation included)
    # a line with an overlap: the force on section A's contact wire at each position (the
    # rest is on B's), and how many contact wires the head touches there
    force_A_N: np.ndarray | None = None
    wires_touched: np.ndarray | None = None


def positions_in_spans(model: CatenaryModel, spans: list[int], step_m: float) -> np.ndarray:
    """Node indices every ``step_m`` along the 0-based ``spans``, both supports included."""
    mesh = model.mesh
    h = mesh.element_length_m
    k = step_m / h
    if not (np.isfinite(step_m) and step_m > 0) or abs(k - round(k)) > 1e-6 * max(k, 1.0):
        raise InputError(f"--step: {step_m:g} m must be a positive multiple of the element "
                         f"length {h:g} m")
    stride = int(round(k))
    bad = [s + 1 for s in spans if not 0 <= s < mesh.n_spans]
    if bad:
        raise InputError(f"--span: {bad} outside the line's spans 1..{mesh.n_spans}")
    nodes = set()
    sup = mesh.support_nodes
    for s in spans:
        per = int(sup[s + 1] - sup[s])
        local = list(range(0, per, stride)) + [per]
        nodes.update(int(sup[s]) + j for j in local)
    return np.array(sorted(nodes), dtype=int)


def elasticity(model: CatenaryModel, nodes: np.ndarray, force_N: float,
               gravity: StaticState | None = None) -> ElasticityResult:
    """Elasticity of the contact wire at mesh ``nodes`` under an upward point force
    ``force_N`` (see the module docstring)."""
    if not (np.isfinite(force_N) and force_N > 0):
        raise InputError(f"--force: must be a finite force > 0 N, got {force_N:g}")
    t0 = time.perf_counter()
    if model.contact_wires is not None:  # in the overlap the head presses on two wires
        return overlap_elasticity(model, nodes, force_N, gravity, t0)
    st = gravity if gravity is not None else solve_static(model)
    nodes = np.asarray(nodes, dtype=int)
    dofs = model.mesh.dof(nodes, W_C)
    cb = sla.cholesky_banded(to_banded_upper(stiffness_with(model, st.active),
                                              model.half_bandwidth))
    rhs = np.zeros((model.n_dof, len(nodes)))
    rhs[dofs, np.arange(len(nodes))] = force_N
    du = sla.cho_solve_banded((cb, False), rhs)  # one column per position
    s0 = model.dropper_stretch(st.u)
    ds = du[model.dropper_m_dof] - du[model.dropper_c_dof]  # (n_droppers, n_positions)
    taut = (s0[:, None] + ds) > 0.0
    changed = np.any(taut != st.active[:, None], axis=0)
    e = du[dofs, np.arange(len(nodes))] / force_N
    slack = np.zeros(len(nodes), dtype=int)
    for i in np.flatnonzero(changed):
        f = np.zeros(model.n_dof)
        f[dofs[i]] = force_N
        sol = solve_static(model, f_ext=f, initial_active=st.active)
        e[i] = (sol.u[dofs[i]] - st.u[dofs[i]]) / force_N
        slack[i] = int(np.sum(st.active & ~sol.active))
    span = np.minimum(np.searchsorted(model.mesh.support_nodes, nodes, side="right") - 1,
                      model.mesh.n_spans - 1)
    return ElasticityResult(x_m=nodes * model.mesh.element_length_m, elasticity_m_N=e,
                            force_N=float(force_N), span=span, slack_droppers=slack,
                            nonlinear=changed, time_s=time.perf_counter() - t0)


def span_summary(r: ElasticityResult, span: int, span_m) -> dict:
    """Maximum, minimum and non-uniformity (e_max - e_min)/(e_max + e_min) over one span,
    both of its supports included. ``span_m``: the span length, or every support's position
    (a line given span by span)."""
    if np.ndim(span_m):
        lo, hi = float(span_m[span]), float(span_m[span + 1])
    else:
        lo, hi = span * span_m, (span + 1) * span_m
    sel = (r.x_m >= lo - 1e-9) & (r.x_m <= hi + 1e-9)
    e = r.elasticity_m_N[sel]
    x = r.x_m[sel]
    i_max, i_min = int(np.argmax(e)), int(np.argmin(e))
    extra = ({} if r.wires_touched is None
             else {"shared_positions": int(np.sum(r.wires_touched[sel] == 2))})
    return {**extra, "span": span + 1, "e_max_mm_N": float(e[i_max] * 1e3),
            "x_max_m": float(x[i_max]), "e_min_mm_N": float(e[i_min] * 1e3),
            "x_min_m": float(x[i_min]),
            "non_uniformity": float((e[i_max] - e[i_min]) / (e[i_max] + e[i_min])),
            "positions": int(sel.sum()), "nonlinear_positions": int(r.nonlinear[sel].sum())}


CHUNK = 64  # right-hand sides solved at once on a line with an overlap (memory: n_dof each)
TOL_M = 1e-10  # the two touched wires' heights agree to this (m)


def overlap_elasticity(model: CatenaryModel, nodes: np.ndarray, force_N: float,
                       gravity: StaticState | None = None,
                       t0: float | None = None) -> ElasticityResult:
    """:func:`elasticity` on a line with an overlap: the rigid head under every contact wire
    present (module docstring)."""
    if not (np.isfinite(force_N) and force_N > 0):
        raise InputError(f"--force: must be a finite force > 0 N, got {force_N:g}")
    t0 = time.perf_counter() if t0 is None else t0
    F = float(force_N)
    st = gravity if gravity is not None else solve_static(model)
    nodes = np.asarray(nodes, dtype=int)
    wires = model.contact_wires
    # the contact wires at each position: (w DOF, rest height) of each, A's first
    present = []
    for nd in nodes:
        here = []
        for k, (lo, hi, w, r) in enumerate(wires):
            if lo <= nd <= hi:
                here.append((k, int(w[nd - lo]), float(r[nd - lo])))
        present.append(here)
    cols = [(i, k, d) for i, here in enumerate(present) for (k, d, _) in here]
    cb = sla.cholesky_banded(to_banded_upper(stiffness_with(model, st.active),
                                              model.half_bandwidth))
    s0 = model.dropper_stretch(st.u)
    dm, dc = model.dropper_m_dof, model.dropper_c_dof
    resp: dict = {}  # (position, wire) -> (du at that position's wires, dropper stretches)
    for a in range(0, len(cols), CHUNK):
        part = cols[a:a + CHUNK]
        rhs = np.zeros((model.n_dof, len(part)))
        for j, (_, _, d) in enumerate(part):
            rhs[d, j] = F
        du = sla.cho_solve_banded((cb, False), rhs)
        for j, (i, k, _) in enumerate(part):
            at = np.array([du[d, j] for (_, d, _) in present[i]])
            resp[(i, k)] = (at, du[dm, j] - du[dc, j])
    n = len(nodes)
    e = np.empty(n)
    fa = np.zeros(n)
    touched = np.zeros(n, dtype=int)
    changed = np.zeros(n, dtype=bool)
    slack = np.zeros(n, dtype=int)
    for i, here in enumerate(present):
        dofs = np.array([d for (_, d, _) in here])
        z0 = np.array([rr for (_, _, rr) in here]) + st.u[dofs]
        if len(here) == 1:
            k, d, _ = here[0]
            at, ds = resp[(i, k)]
            e[i] = at[0] / F
            fa[i] = F if k == 0 else 0.0
            touched[i] = 1
            changed[i] = bool(np.any(((s0 + ds) > 0.0) != st.active))
            if changed[i]:
                f = np.zeros(model.n_dof)
                f[d] = F
                sol = solve_static(model, f_ext=f, initial_active=st.active)
                e[i] = (sol.u[d] - st.u[d]) / F
                slack[i] = int(np.sum(st.active & ~sol.active))
            continue
        if len(here) != 2:
            raise InputError(f"elasticity: {len(here)} contact wires at node {nodes[i]}; the head "
                             "is modelled under one or two")
        (ka, _, _), (kb, _, _) = here
        ga, dsa = resp[(i, ka)]
        gb, dsb = resp[(i, kb)]
        base = float(np.min(z0))

        def lin(alpha, ga=ga, gb=gb, z0=z0):  # the wires' heights, share alpha on the first
            return z0 + alpha * ga + (1.0 - alpha) * gb

        alpha = _share(lambda al: float(np.subtract(*lin(al))))
        ds = alpha * dsa + (1.0 - alpha) * dsb
        changed[i] = bool(np.any(((s0 + ds) > 0.0) != st.active))
        if not changed[i]:
            z = lin(alpha)
        else:
            cache = {}

            def solved(al, dofs=dofs, z0=z0, cache=cache):
                f = np.zeros(model.n_dof)
                f[dofs[0]] += al * F
                f[dofs[1]] += (1.0 - al) * F
                sol = solve_static(model, f_ext=f, initial_active=st.active)
                cache[al] = sol
                return z0 + sol.u[dofs] - st.u[dofs]

            alpha = _share(lambda al: float(np.subtract(*solved(al))))
            sol = cache[alpha] if alpha in cache else None
            if sol is None:
                solved(alpha)
                sol = cache[alpha]
            z = z0 + sol.u[dofs] - st.u[dofs]
            slack[i] = int(np.sum(st.active & ~sol.active))
        zh = z[0] if alpha >= 1.0 else (z[1] if alpha <= 0.0 else 0.5 * (z[0] + z[1]))
        e[i] = (zh - base) / F
        fa[i] = alpha * F if ka == 0 else (1.0 - alpha) * F
        touched[i] = 1 if alpha in (0.0, 1.0) else 2
    span = np.minimum(np.searchsorted(model.mesh.support_nodes, nodes, side="right") - 1,
                      model.mesh.n_spans - 1)
    return ElasticityResult(x_m=nodes * model.mesh.element_length_m, elasticity_m_N=e,
                            force_N=F, span=span, slack_droppers=slack, nonlinear=changed,
                            time_s=time.perf_counter() - t0, force_A_N=fa,
                            wires_touched=touched)


def _share(diff, max_iter: int = 60) -> float:
    """The head's share on the first of two wires: ``diff(alpha)`` is the first wire's height
    less the second's with the share alpha of the force on the first (increasing in alpha).
    0 when the second alone, loaded fully, stays at or below the first; 1 the other way
    round; else the root (regula falsi, Illinois: ``diff`` is linear, or piecewise linear
    where droppers slacken)."""
    d0 = diff(0.0)
    if d0 >= 0.0:
        return 0.0
    d1 = diff(1.0)
    if d1 <= 0.0:
        return 1.0
    a, b, fa_, fb = 0.0, 1.0, d0, d1
    side = 0
    for _ in range(max_iter):
        c = b - fb * (b - a) / (fb - fa_)
        fc = diff(c)
        if abs(fc) <= TOL_M or b - a < 1e-15:
            return c
        if fc * fb > 0:
            b, fb = c, fc
            if side == -1:
                fa_ *= 0.5
            side = -1
        else:
            a, fa_ = c, fc
            if side == 1:
                fb *= 0.5
            side = 1
    raise ModelError("elasticity: the head's share between the two contact wires did not "
                     f"settle in {max_iter} steps")
