"""The pieces of the many-coordinate line effects: the wire height profile's B-spline basis,
its smoothness prior, the rule that chooses the prior's weight, the prior rows the fit
appends, and the synthetic truth's profile (tests/test_calibration_line_truths.py recovers
them end to end, gated)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from orchestrator.coupling import effects as fx
from orchestrator.workflows.calibration.prior import (
    NULL_RIDGE,
    choose_weight,
    penalty_matrix,
    prior_rows,
    stack_prior,
)
from orchestrator.workflows.synth.effects import wire_profile_m, wire_profile_terms


def test_the_profile_basis_reproduces_constants_and_lines_and_its_slope():
    x_from, n = fx.profile_grid(100.0, 200.0, 6.25)
    assert (x_from, n) == (93.75, 19)  # 16 steps over the stretch, one more each side, + 1
    x = np.linspace(100.0, 200.0, 801)
    B = fx.profile_basis(x, x_from, 6.25, n)
    # cubic B-splines: a partition of unity, and linear coefficients give the line itself
    assert B.sum(axis=1) == pytest.approx(np.ones(len(x)), abs=1e-12)
    knots = x_from + 6.25 * np.arange(n)
    assert B @ knots == pytest.approx(x, abs=1e-9)
    # every point of the stretch lies under four B-splines (two at a knot: 1/6, 2/3, 1/6)
    assert np.all(np.count_nonzero(B > 0, axis=1) >= 3)
    c = np.sin(knots / 7.0)
    for xi in (100.0, 131.3, 162.5, 199.9):
        e, de = fx.profile_height(xi, x_from, 6.25, c)
        assert e == pytest.approx(float(fx.profile_basis([xi], x_from, 6.25, n)[0] @ c))
        h = 1e-5
        fd = (fx.profile_height(xi + h, x_from, 6.25, c)[0]
              - fx.profile_height(xi - h, x_from, 6.25, c)[0]) / (2 * h)
        assert de == pytest.approx(fd, rel=1e-6, abs=1e-9)
    # zero two steps beyond the end coefficients: none before the line's start
    assert fx.profile_height(x_from - 2 * 6.25, x_from, 6.25, c) == (0.0, 0.0)
    assert fx.profile_height(0.0, x_from, 6.25, c) == (0.0, 0.0)


def test_the_second_difference_leaves_lines_unpenalised_and_measures_curvature():
    D = fx.second_difference(7)
    i = np.arange(7.0)
    assert D @ (3.0 + 2.0 * i) == pytest.approx(np.zeros(5), abs=1e-12)
    assert D @ (i ** 2) == pytest.approx(2.0 * np.ones(5))
    spec = fx.profile_specs(100.0, 200.0, 6.25)[0]
    P, c = penalty_matrix(spec)
    assert P.shape == (19 - 2 + 19, 19) and not np.any(c)
    # the small ridge on the coefficients fixes the second difference's null space
    assert np.linalg.matrix_rank(P) == 19
    assert P[17:] == pytest.approx(math.sqrt(NULL_RIDGE) * np.eye(19))


def test_the_profile_candidate_round_trips_and_switches_the_irregularity_on():
    spec = fx.profile_specs(100.0, 200.0, 6.25)[0]
    assert spec.key == "wire_irregularity[profile 6.25 m]" and spec.penalty
    th = np.linspace(-1e-3, 2e-3, len(spec.fit))
    p = spec.params(th, {"wavelength_m": 6.25, "profile_m": ()})
    assert p["profile_from_m"] == 93.75 and p["profile_step_m"] == 6.25
    assert p["amplitude_m"] == 0.0 and spec.theta(p) == pytest.approx(th)
    assert fx.is_on("wire_irregularity", p)
    assert not fx.is_on("wire_irregularity", {**p, "profile_m": (0.0,) * len(th)})
    # the gap port reads the head lower by the profile, relative to its start value
    kin = SimpleNamespace(position=lambda t: 120.0 + 80.0 * t, speed=lambda t: 80.0)
    ctx = fx.PortContext(kin=kin, static_force_N=100.0, span_m=50.0, x0_m=95.0)

    class Head:
        def head(self):
            return 0.01, 0.0

    port = fx.wrap(Head(), {"wire_irregularity": p}, ctx, None)
    e, de = fx.profile_height(120.0, 93.75, 6.25, th)
    e0, _ = fx.profile_height(95.0, 93.75, 6.25, th)
    z, v = port.head()
    assert z == pytest.approx(0.01 - (e - e0)) and v == pytest.approx(-80.0 * de)


def test_the_weight_rule_picks_a_smoothing_between_overfitting_and_flattening():
    """A profile seen through a blur (the dynamics smooth the wire's short wavelengths):
    without a prior its short wavelengths are fitted to the noise, with a heavy one the
    profile is flattened; the held-out folds' weight recovers it better than either end of
    the grid, and the two records' noises are independent."""
    rng = np.random.default_rng(4)
    x_from, n = fx.profile_grid(0.0, 100.0, 5.0)
    knots = x_from + 5.0 * np.arange(n)
    truth = 2e-3 * np.sin(2 * np.pi * knots / 37.0) + 1e-3 * np.cos(2 * np.pi * knots / 17.0)
    x = np.linspace(0.0, 100.0, 400)
    B = fx.profile_basis(x, x_from, 5.0, n)
    G = np.exp(-0.5 * ((x[:, None] - x[None, :]) / 3.0) ** 2)
    G /= G.sum(axis=1, keepdims=True)
    J1 = 5e3 * G @ B  # two runs: N per m of coefficient (in u of 1 m steps here)
    J = np.vstack([J1, 0.8 * J1])
    r0 = -(J @ truth) + rng.normal(0.0, 2.0, len(J))  # measurement - model at u = 0
    masks = [np.arange(len(J)) < 400, np.arange(len(J)) >= 400]
    P = np.vstack([fx.second_difference(n), math.sqrt(NULL_RIDGE) * np.eye(n)])
    lo, hi = -np.ones(n), np.ones(n)
    w, table = choose_weight(J, r0, P, np.zeros(len(P)), masks, lo, hi)
    weights = [q[0] for q in table]
    assert weights[0] < w < weights[-1]

    def err(wt):
        from scipy.optimize import lsq_linear
        u = lsq_linear(np.vstack([J, math.sqrt(wt) * P]),
                       -np.concatenate([r0, np.zeros(len(P))]), bounds=(lo, hi)).x
        return float(np.linalg.norm(B @ (u - truth)) / np.linalg.norm(B @ truth))

    errs = [err(q) for q in weights]
    # better than both ends by half, and within 1.5 times the best weight of the grid (the
    # one that knowing the truth would pick)
    assert err(w) < 0.5 * errs[0] and err(w) < 0.5 * errs[-1]
    assert err(w) <= 1.5 * min(errs), (err(w), min(errs))


def test_the_prior_rows_are_the_weighted_penalty_in_the_fits_scaled_coordinates():
    spec = fx.profile_specs(100.0, 120.0, 5.0)[0]
    spec = type(spec)(**{**spec.__dict__, "penalty_weight": 4.0})
    n = len(spec.fit)
    other = fx.library(50.0, 8)[0]  # aero_uplift: no prior
    start = np.concatenate([[0.001], np.linspace(0.0, 1e-3, n)])
    step = np.concatenate([[2e-3], np.full(n, 1e-3)])
    stack = SimpleNamespace(items=[(other, None, None), (spec, None, None)], start=start,
                            step=step)
    u = np.random.default_rng(0).normal(size=n + 1)
    P, c = penalty_matrix(spec)
    th = start[1:] + u[1:] * step[1:]
    assert prior_rows(stack, u) == pytest.approx(2.0 * P @ (th - c))
    A, _ = stack_prior(stack)
    assert not np.any(A[:, 0])  # the uplift's coordinate carries no prior
    assert stack_prior(SimpleNamespace(items=[(other, None, None)], start=start[:1],
                                       step=step[:1]))[0].shape == (0, 1)


def test_the_truths_profile_has_its_rms_many_wavelengths_and_its_slope():
    p = {"rms_m": 0.002, "wavelength_min_m": 12.0, "wavelength_max_m": 40.0, "seed": 1.0}
    a, k, _ = wire_profile_terms(p)
    lam = 2 * np.pi / k
    assert len(set(np.round(lam, 3))) == 6 and np.all((lam >= 12.0) & (lam <= 40.0))
    assert math.sqrt(0.5 * float(np.sum(a ** 2))) == pytest.approx(0.002)
    x = np.arange(0.0, 20000.0, 0.25)
    e, _ = wire_profile_m(p, x, -1e9)
    assert float(np.sqrt(np.mean(e ** 2))) == pytest.approx(0.002, rel=0.05)
    e1, de1 = wire_profile_m(p, 130.0, 0.0)
    h = 1e-5
    fd = (wire_profile_m(p, 130.0 + h, 0.0)[0] - wire_profile_m(p, 130.0 - h, 0.0)[0]) / (2 * h)
    assert de1 == pytest.approx(fd, rel=1e-6)
    assert wire_profile_m(p, 0.0, 0.0) == (0.0, 0.0)  # faded in from the start position
    assert wire_profile_m({**p, "seed": 2.0}, 130.0, 0.0)[0] != e1


def test_each_droppers_own_error_adds_to_its_length_and_is_tried_after_the_pattern():
    from orchestrator.scenario import apply_overrides, load_scenario
    from orchestrator.workflows.calibration.location import late_candidates, late_specs

    sc = apply_overrides(load_scenario("scenarios/paper.toml"),
                         {"catenary.n_spans": 5, "simulation.eval_last_span": 4,
                          "catenary.element_length_m": 0.25})
    cat = sc.catenary
    m0 = fx.line_model(cat, {})
    err = (0.002, -0.001, 0.003)
    m = fx.line_model(cat, {"dropper_lengths": {"from_m": 105.0, "errors_m": err}})
    x_d = m.mesh.dropper_nodes * m.mesh.element_length_m
    j = int(np.argmin(np.abs(x_d - 105.0)))  # the dropper at 104.5 m and the next two
    assert x_d[j] == 104.5
    d = m.dropper_length_m - m0.dropper_length_m
    assert d[j:j + 3] == pytest.approx(err) and not np.any(np.delete(d, [j, j + 1, j + 2]))
    with pytest.raises(Exception, match="dropper_lengths.errors_m: 3 values"):
        fx.line_model(cat, {"dropper_lengths": {"from_m": 245.0, "errors_m": err}})
    assert fx.is_on("dropper_lengths", {"from_m": 0.0, "errors_m": (0.0, 1e-4)})
    assert not fx.is_on("dropper_lengths", {"from_m": 0.0, "errors_m": ()})
    # the recorded droppers, each a coordinate with a ridge prior
    runs = [SimpleNamespace(x_m=np.linspace(100.0, 200.0, 50)) for _ in range(2)]
    late = late_specs(runs, cat)
    (spec,) = late["droppers"]
    assert len(spec.fit) == 16 and spec.penalty == "ridge"  # 8 droppers in each of 2 spans
    assert dict(spec.fixed)["from_m"] == 104.5
    # from the runs' start position: the droppers and the profile before the record too
    early = late_specs(runs, cat, 0.0)
    assert len(early["droppers"][0].fit) == 32 and dict(early["droppers"][0].fixed)[
        "from_m"] == 4.5
    assert dict(early["profile"][0].fixed)["profile_from_m"] == -6.25
    assert len(early["profile"][0].fit) == 35
    p = spec.params(np.arange(16) * 1e-4, {})
    assert p["errors_m"][3] == pytest.approx(3e-4) and spec.theta(p)[3] == pytest.approx(3e-4)
    # the profile always, last; each dropper's own error only once droppers are seen off
    kept = [SimpleNamespace(spec=SimpleNamespace(name="tension"))]
    assert [s.name for s in late_candidates(late, kept)] == ["wire_irregularity"]
    kept.append(SimpleNamespace(spec=SimpleNamespace(name="dropper_pattern")))
    assert [s.name for s in late_candidates(late, kept)] == ["wire_irregularity",
                                                            "dropper_lengths"]
    assert late_specs(runs[:1], cat) == {}  # one record: its halves hold other positions
