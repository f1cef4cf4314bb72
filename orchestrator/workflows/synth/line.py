"""The truth's own line: dropper length errors, a missing dropper, a raised support.

The truth builds its catenary itself, from :mod:`catenary_fe` and nothing of a calibration
library (the two sides share only the folder format), and hands it to
:func:`orchestrator.coupling.prepare` (``line=``). Its forms differ from a library's plain
ones on purpose:

- ``dropper_errors``: every dropper of the line its own length error, drawn once (seeded)
  from a normal distribution of ``sigma_m`` about a per-position bias
  ``bias_m * (2*xi - 1)`` (xi the dropper's position in its span over the span: lengths
  measured out from the wrong end of a tilted survey). A pattern repeated in every span is
  the nearest plain form: the per-position mean of the errors over the recorded spans;
- ``missing_dropper``: the dropper nearest ``x_m`` is not there: its stiffness, mass and
  weight are removed from the model (a plain form lengthens it until it hangs slack, and
  keeps its mass);
- ``support_height``: the support nearest ``x_m`` stands ``offset_m`` higher: the rest
  heights of its messenger support and its registration arm (their ground springs' anchors)
  are raised, on the truth's own mesh, with the droppers cut for the design;
- ``support_stiffness``: the support nearest ``x_m`` has a registration arm of
  ``registration_arm_factor`` times the design's stiffness and a messenger support of
  ``messenger_support_factor`` times (each its own factor, where a plain form has one on
  both); the droppers are cut for the design line, so the support's static height moves
  with its stiffness.

The droppers are otherwise the design's, cut by the truth for its own mesh
(:func:`catenary_fe.static.corrected_dropper_lengths` of the truth's catenary).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import scipy.sparse as sp

from catenary_fe.design import design_droppers
from catenary_fe.mesh import W_C, W_M
from catenary_fe.model import CatenaryModel, build_model, dropper_stiffness
from catenary_fe.params import CatenaryParams
from catenary_fe.static import StaticState, corrected_dropper_lengths, solve_static

LINE_TRUTHS = ("dropper_errors", "missing_dropper", "support_height", "support_stiffness")


def dropper_errors_m(params: dict[str, float], cat: CatenaryParams) -> np.ndarray:
    """The length error of every dropper (m, longer positive), shape (spans, droppers per
    span): ``bias_m*(2*xi - 1)`` plus a normal draw of ``sigma_m`` (seeded by ``seed``)."""
    xi = np.asarray(cat.dropper_x_m, dtype=float) / cat.span_m
    bias = params["bias_m"] * (2.0 * xi - 1.0)
    rng = np.random.default_rng(int(params["seed"]))
    return bias[None, :] + rng.normal(0.0, params["sigma_m"], (cat.n_spans, len(xi)))


def recorded_spans(cat: CatenaryParams, record_m: tuple[float, float]) -> np.ndarray:
    """0-based indices of the spans the recorded stretch covers (in part or whole)."""
    k = np.arange(cat.n_spans)
    a, b = record_m
    return k[(k * cat.span_m < b) & ((k + 1) * cat.span_m > a)]


def nearest_dropper(cat: CatenaryParams, x_m: float) -> tuple[int, float]:
    """Index along the line and position (m) of the dropper nearest ``x_m``."""
    x = (np.arange(cat.n_spans)[:, None] * cat.span_m
         + np.asarray(cat.dropper_x_m, dtype=float)[None, :]).ravel()
    j = int(np.argmin(np.abs(x - x_m)))
    return j, float(x[j])


def nearest_support(cat: CatenaryParams, x_m: float) -> tuple[int, float]:
    k = int(np.clip(np.rint(x_m / cat.span_m), 0, cat.n_spans))
    return k, k * cat.span_m


def check_line_truths(effects: dict[str, dict[str, float]], cat: CatenaryParams) -> list[str]:
    """Problems of the line truths against the line, one line each."""
    out = []
    length = cat.n_spans * cat.span_m
    for name in ("missing_dropper", "support_height", "support_stiffness"):
        p = effects.get(name)
        if p and not 0.0 <= p["x_m"] <= length:
            out.append(f"--effect {name}: x_m={p['x_m']:g} m lies off the line (0 to "
                       f"{length:g} m)")
    for name in ("support_height", "support_stiffness"):
        p = effects.get(name)
        if p and 0.0 <= p["x_m"] <= length:
            k, _ = nearest_support(cat, p["x_m"])
            if k in (0, cat.n_spans):
                out.append(f"--effect {name}: x_m={p['x_m']:g} m is nearest the line's "
                           "end, where the wires are anchored: choose an inner support")
    p = effects.get("support_height")
    if p and 0.0 <= p["x_m"] <= length:
        if abs(p["offset_m"]) > 0.1:
            out.append(f"--effect support_height: offset_m={p['offset_m']:g} m is more than "
                       "0.1 m")
    p = effects.get("dropper_errors")
    if p and (p["sigma_m"] > 0.02 or abs(p["bias_m"]) > 0.03):
        out.append(f"--effect dropper_errors: sigma_m={p['sigma_m']:g}, bias_m="
                   f"{p['bias_m']:g} m: dropper errors beyond 20 mm (sigma) or 30 mm (bias) "
                   "are not a line in service")
    return out


def _without_dropper(model: CatenaryModel, j: int) -> CatenaryModel:
    """``model`` with dropper ``j`` (index along the line) removed: its stiffness, its
    lumped masses and its weight (and its clamps') taken out."""
    cat = model.params
    dm, dc = model.dropper_m_dof, model.dropper_c_dof
    n = model.n_dof
    K = (model.K - dropper_stiffness(dm[[j]], dc[[j]], model.dropper_stiffness_N_m, n)).tocsr()
    g = cat.gravity_m_s2
    m_d = cat.dropper_weight_N / g
    dM = np.zeros(n)
    dM[dm[j]] += m_d / 2 + cat.dropper_clamp_mass_messenger_kg
    dM[dc[j]] += m_d / 2 + cat.dropper_clamp_mass_contact_kg
    M = (model.M - sp.diags(dM)).tocsr()
    f = model.f_gravity.copy()
    f[dm[j]] += cat.dropper_weight_N / 2 + cat.dropper_clamp_mass_messenger_kg * g
    f[dc[j]] += cat.dropper_weight_N / 2 + cat.dropper_clamp_mass_contact_kg * g
    for A in (K, M):
        A.eliminate_zeros()
    keep = np.arange(model.n_droppers) != j
    mesh = model.mesh
    mesh = replace(mesh, dropper_nodes=mesh.dropper_nodes[keep],
                   dropper_span=mesh.dropper_span[keep],
                   dropper_in_span=mesh.dropper_in_span[keep])
    return replace(model, mesh=mesh, K=K, M=M, f_gravity=f, dropper_m_dof=dm[keep],
                   dropper_c_dof=dc[keep], dropper_length_m=model.dropper_length_m[keep])


def truth_line(cat: CatenaryParams, effects: dict[str, dict[str, float]]
               ) -> tuple[CatenaryModel, StaticState, dict]:
    """The truth's catenary with its line truths, its static state under gravity, and what
    was changed (for the answer key)."""
    lengths, _ = corrected_dropper_lengths(cat)
    model = build_model(cat, lengths)
    info: dict = {}
    p = effects.get("dropper_errors")
    if p:
        err = dropper_errors_m(p, cat)
        model = replace(model, dropper_length_m=model.dropper_length_m + err.ravel())
        info["dropper_errors_m"] = err.tolist()
    p = effects.get("support_height")
    if p:
        k, x = nearest_support(cat, p["x_m"])
        node = model.mesh.support_nodes[k]
        f = model.f_gravity.copy()
        # a ground spring k*(u - a) with its anchor a raised by the offset
        f[model.mesh.dof(node, W_M)] += cat.messenger_support_stiffness_N_m * p["offset_m"]
        f[model.mesh.dof(node, W_C)] += cat.registration_arm_stiffness_N_m * p["offset_m"]
        model = replace(model, f_gravity=f)
        info["support"] = {"index": k, "x_m": x}
    p = effects.get("support_stiffness")
    if p:
        k, x = nearest_support(cat, p["x_m"])
        node = model.mesh.support_nodes[k]
        dofs = [model.mesh.dof(node, W_M), model.mesh.dof(node, W_C)]
        dk = [(p["messenger_support_factor"] - 1.0) * cat.messenger_support_stiffness_N_m,
              (p["registration_arm_factor"] - 1.0) * cat.registration_arm_stiffness_N_m]
        D = sp.csr_matrix((dk, (dofs, dofs)), shape=model.K.shape)
        model = replace(model, K=(model.K + D).tocsr(), K_wires=(model.K_wires + D).tocsr())
        info["support_stiffness"] = {"index": k, "x_m": x}
    p = effects.get("missing_dropper")
    if p:
        j, x = nearest_dropper(cat, p["x_m"])
        model = _without_dropper(model, j)
        info["missing_dropper"] = {"index": j, "x_m": x}
    return model, solve_static(model), info


def line_equivalents(effects: dict[str, dict[str, float]], cat: CatenaryParams,
                     record_m: tuple[float, float]) -> dict[str, dict]:
    """What a library's plain line forms should recover (``library_equivalent``), each with
    the plain form's name under ``effect``."""
    out: dict[str, dict] = {}
    p = effects.get("dropper_errors")
    if p:
        err = dropper_errors_m(p, cat)[recorded_spans(cat, record_m)]
        out["dropper_errors"] = {"effect": "dropper_pattern",
                                 "pattern_m": np.mean(err, axis=0).tolist(),
                                 "bias_m": (p["bias_m"] * (2.0 * np.asarray(
                                     cat.dropper_x_m) / cat.span_m - 1.0)).tolist()}
    p = effects.get("missing_dropper")
    if p:
        j, x = nearest_dropper(cat, p["x_m"])
        jj = j % cat.n_droppers
        stretch = float(design_droppers(cat).load_N[jj] / cat.dropper_stiffness_N_m)
        out["missing_dropper"] = {"effect": "dropper_defect", "x_m": x,
                                  "slack_beyond_m": stretch}
    p = effects.get("support_height")
    if p:
        _, x = nearest_support(cat, p["x_m"])
        out["support_height"] = {"effect": "support_height", "x_m": x,
                                 "offset_m": p["offset_m"]}
    p = effects.get("support_stiffness")
    if p:
        _, x = nearest_support(cat, p["x_m"])
        # the plain form has one factor on both springs: the one that is changed (the
        # messenger's bracket, 1e7 N/m, is rigid to the force for any factor above about
        # 0.1; the registration arm's 213 N/m matters from a factor of about 2 up)
        f = p["messenger_support_factor"] if p["messenger_support_factor"] != 1.0 \
            else p["registration_arm_factor"]
        out["support_stiffness"] = {"effect": "support_stiffness", "x_m": x, "factor": f}
    return out


__all__ = ["LINE_TRUTHS", "truth_line", "line_equivalents", "check_line_truths",
           "dropper_errors_m", "recorded_spans", "nearest_dropper", "nearest_support"]
