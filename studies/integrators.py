"""Which time integration reaches the statistics' dt -> 0 limit at the fewest banded solves?

Part 1, single-DOF (no run): the relative frequency (period) error and the algorithmic
damping ratio per step of each candidate on ``u'' + w^2 u = 0``, from the eigenvalues of its
one-step map (built by stepping the unit states), beside the closed forms where there is
one, at the steps where 1, 2 and 4 banded solves are spent per millisecond on a 75 Hz wave
(the Doppler-shifted top of the 20 Hz band ahead of a pantograph at 350 km/h,
docs/results.md section 7):

- ``trapezoidal``: Newmark average acceleration (today), one solve a step; closed form
  ``2 atan(w dt/2)/(w dt) - 1``;
- ``bathe``: Bathe's composite scheme (trapezoidal over dt/2, then the three-point backward
  Euler over dt/2: two factors, two solves a step);
- ``gen-alpha(rho)``: Chung-Hulbert generalised-alpha with spectral radius rho at infinity
  (one solve a step);
- ``gauss2``: 2-stage Gauss-Legendre (the (2,2) Pade approximant of exp, fourth order): one
  complex pair solve a step, counted as 2 real solves (a complex banded substitution does
  four real multiply-adds per real one; its latency chain is about twice as long);
- ``corrected-mass``: the trapezoidal rule with the dispersion-corrected mass
  (catenary_fe.dynamic.dispersion_corrected_mass), one solve a step; on a string wave of
  k h = 0.9 (75 Hz on the contact wire at 0.25 m), from the Bloch eigenvalue of the
  periodic chain of Hermite elements.

Part 2, runs: the monolithic reference (``pcsim run --reference``: the 3-DOF pantograph inside
the catenary's step), paper scenario at 0.25 m, dt = H, force recorded every 1 ms, for each
speed, integrator and step, against the trapezoidal rule at dt = 0.0625 ms: std, loss of
contact, max, min, the number of global banded solves per millisecond and the wall time.
Results go to ``studies/integrators.json`` (merged with what is there: speeds can be run in
separate processes, ``--table`` prints what is stored).

    python studies/integrators.py --sdof
    python studies/integrators.py --speeds 250 350 [--dt 0.001 0.0005 0.00025]
    python studies/integrators.py --table
    python studies/integrators.py --element-length 0.05 --speeds 350 --dt 0.00025
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import scipy.linalg as sla

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent)]

OUT = HERE / "integrators.json"
REF_DT = 6.25e-5
F_WAVE = 75.0  # Hz


# ---------------------------------------------------------------- part 1: single DOF
def _trap(u, v, w, h):
    a = -w * w * u
    # Newmark beta 1/4 gamma 1/2
    u1 = (u + h * v + h * h / 4 * a) / (1 + w * w * h * h / 4)
    a1 = -w * w * u1
    return u1, v + h / 2 * (a + a1)


def _bathe(u, v, w, h):
    uh, vh = _trap(u, v, w, h / 2)
    # three-point backward Euler over the second half: v1 = (u - 4 uh + 3 u1)/h,
    # a1 = (v - 4 vh + 3 v1)/h, a1 = -w^2 u1
    u1 = (-(v - 4 * vh) / h - 3 * (u - 4 * uh) / h**2) / (9 / h**2 + w * w)
    return u1, (u - 4 * uh + 3 * u1) / h


def _gen_alpha(rho):
    am, af = (2 * rho - 1) / (rho + 1), rho / (rho + 1)
    g, b = 0.5 - am + af, 0.25 * (1 - am + af) ** 2

    def step(state, w, h):
        u, v, a = state
        # (1-am) a1 + am a0 + w^2 ((1-af) u1 + af u0) = 0, u1 = u + h v + h^2((1/2-b)a + b a1)
        pu = u + h * v + h * h * (0.5 - b) * a
        a1 = -(am * a + w * w * ((1 - af) * pu + af * u)) / \
            ((1 - am) + w * w * (1 - af) * b * h * h)
        return (pu + h * h * b * a1, v + h * ((1 - g) * a + g * a1), a1)
    return step


def _map(name, w, h):
    """The one-step map of a scheme on u'' + w^2 u = 0 as a matrix."""
    if name == "gauss2":
        A = np.array([[0.0, 1.0], [-w * w, 0.0]]) * h
        eye = np.eye(2)
        return np.linalg.solve(eye - A / 2 + A @ A / 12, eye + A / 2 + A @ A / 12)
    if name.startswith("gen-alpha"):
        step = _gen_alpha(float(name.split("(")[1].rstrip(")")))
        cols = []
        for e in np.eye(3):
            cols.append(step(tuple(e), w, h))
        return np.array(cols).T
    f = {"trapezoidal": _trap, "bathe": _bathe}[name]
    return np.array([f(1.0, 0.0, w, h), f(0.0, 1.0, w, h)]).T


def period_error(name, w, h):
    """(relative frequency error, damping ratio) of the principal (oscillating) root."""
    lam = np.linalg.eigvals(_map(name, w, h))
    lam = lam[np.argmax(np.abs(lam.imag))]
    ang = abs(np.angle(lam))
    return ang / (w * h) - 1.0, -math.log(abs(lam)) / ang


def corrected_mass_error(kh, nu):
    """Frequency error of the trapezoidal rule with the corrected mass on a tensioned
    string wave (Hermite elements, Bloch eigenvalue; rho = T = 1, h = 1), wave number k,
    Courant number nu = c dt/h."""
    from catenary_fe.elements import consistent_mass, tension_stiffness

    def bloch(Ae):
        e = np.exp(1j * kh)
        return Ae[:2, :2] + Ae[2:, 2:] + Ae[:2, 2:] * e + Ae[2:, :2] / e
    D = np.zeros((4, 4))
    D[np.ix_([0, 2], [0, 2])] = np.array([[1.0, -1.0], [-1.0, 1.0]])  # linear K, T/h = 1
    dt = nu
    M = consistent_mass(1.0, 1.0) - dt * dt / 6 * D
    w2 = sla.eigvalsh(bloch(tension_stiffness(1.0, 1.0)), bloch(M)).min()
    W = 2 / dt * math.atan(math.sqrt(w2) * dt / 2)
    return W / kh - 1.0


SOLVES = {"trapezoidal": 1, "bathe": 2, "gen-alpha(0.9)": 1, "gen-alpha(0.6)": 1,
          "gauss2": 2}


def sdof_table() -> dict:
    w = 2 * math.pi * F_WAVE
    rows = {}
    print(f"period error per scheme on a {F_WAVE:g} Hz wave, at the step giving N solves per ms")
    print(f"{'scheme':>16} {'solves/step':>11} " + " ".join(
        f"{'N=' + str(n) + ' err %':>13} {'damp %':>8}" for n in (1, 2, 4)))
    for name, s in SOLVES.items():
        cells, out = [], []
        for n in (1, 2, 4):
            h = 1e-3 * s / n
            e, z = period_error(name, w, h)
            cells.append(f"{100 * e:13.4f} {100 * z:8.4f}")
            out.append({"solves_per_ms": n, "dt_s": h, "freq_err": e, "damping": z})
        rows[name] = out
        print(f"{name:>16} {s:>11} " + " ".join(cells))
    # check against the closed forms
    from catenary_fe.dynamic import frequency_error
    e_t, _ = period_error("trapezoidal", w, 1e-3)
    assert abs(e_t - frequency_error(F_WAVE, 1e-3)) < 1e-12, e_t
    A = 1j * w * 1e-3
    pade = (1 + A / 2 + A * A / 12) / (1 - A / 2 + A * A / 12)
    assert abs(period_error("gauss2", w, 1e-3)[0] - (np.angle(pade) / (w * 1e-3) - 1)) < 1e-12
    # the corrected mass: contact wire (c = 122.4 m/s) at h = 0.25 m
    c, hmesh = math.sqrt(20000 / 1.334), 0.25
    kh = w / c * hmesh
    out = []
    cells = []
    for n in (1, 2, 4):
        dt = 1e-3 / n
        e = corrected_mass_error(kh, c * dt / hmesh)
        out.append({"solves_per_ms": n, "dt_s": dt, "freq_err": e, "damping": 0.0,
                    "kh": kh})
        cells.append(f"{100 * e:13.4f} {0.0:8.4f}")
    rows["corrected-mass"] = out
    print(f"{'corrected-mass':>16} {1:>11} " + " ".join(cells) + f"   (string, k h = {kh:.2f})")
    # orders, measured: the error's slope against dt on log axes
    print("\nmeasured order of the period error (slope of log|err| against log dt, w dt "
          "0.1 -> 0.025):")
    for name in SOLVES:
        hs = np.array([0.1, 0.05, 0.025]) / w
        errs = [abs(period_error(name, w, h)[0]) for h in hs]
        rate = np.polyfit(np.log(hs), np.log(errs), 1)[0]
        print(f"{name:>16}: {rate:.2f}")
        rows[name + " order"] = rate
    for label, fixed_nu in (("fixed mesh k h = 0.9", False), ("fixed nu = 0.5", True)):
        errs, dts = [], []
        for f in (1.0, 0.5, 0.25):
            if fixed_nu:  # refine mesh and step together
                e = corrected_mass_error(kh * f, 0.5)
                dts.append(f)
            else:
                e = corrected_mass_error(kh, c * 1e-3 * f / hmesh)
                dts.append(f)
            errs.append(abs(e))
        rate = np.polyfit(np.log(dts), np.log(errs), 1)[0]
        print(f"{'corrected-mass':>16}: {rate:.2f} ({label})")
        rows["corrected-mass order, " + label] = rate
    return rows


# ---------------------------------------------------------------- part 2: runs
def run_one(speed_kmh: float, integrator: str, dt: float, h: float = 0.25) -> dict:
    from orchestrator.coupling import prepare, run_monolithic
    from orchestrator.results.summary import summarize
    from orchestrator.scenario import apply_overrides, load_scenario

    sc = apply_overrides(load_scenario(), {"catenary.element_length_m": h,
                                           "simulation.time_step_s": dt,
                                           "simulation.macro_step_s": dt,
                                           "simulation.integrator": integrator,
                                           "output.plots": False})
    t = time.perf_counter()
    setup = prepare(sc, speed_kmh)
    s = summarize(setup, run_monolithic(setup, record_every_s=1e-3))
    wall = time.perf_counter() - t
    keys = ("std_N", "loss_of_contact_pct", "max_N", "min_N", "stat_max_N", "mean_N")
    return {**{k: float(s[k]) for k in keys}, "wall_s": wall,
            "solves_per_ms": round(1e-3 / dt)}


def load() -> dict:
    return json.loads(OUT.read_text()) if OUT.exists() else {"runs": {}}


def save_merged(key: str, row: dict) -> None:
    import fcntl
    import tempfile

    with open(Path(tempfile.gettempdir()) / "pcsim_studies_integrators.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # re-read under the lock: another process may
        data = load()  # have added its speeds
        data["runs"][key] = row
        OUT.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")


def run_key(v: float, integ: str, dt: float, h: float = 0.25) -> str:
    """``speed|integrator|dt``, with ``|h`` after it for a mesh other than 0.25 m."""
    return f"{v:g}|{integ}|{dt:g}" + ("" if h == 0.25 else f"|{h:g}")


def table(h: float = 0.25) -> None:
    runs = {k: r for k, r in load()["runs"].items()
            if float((k.split("|") + ["0.25"])[3]) == h}
    print(f"element length {h:g} m")
    speeds = sorted({float(k.split("|")[0]) for k in runs})
    print(f"{'km/h':>5} {'integrator':>15} {'dt ms':>7} {'solves/ms':>9} {'std N':>7} "
          f"{'d std %':>8} {'loss %':>7} {'d loss':>7} {'max N':>7} {'min N':>7} "
          f"{'wall s':>7}")
    for v in speeds:
        ref = runs.get(run_key(v, "trapezoidal", REF_DT, h))
        for k in sorted((k for k in runs if float(k.split("|")[0]) == v),
                        key=lambda k: (k.split("|")[1], -float(k.split("|")[2]))):
            r = runs[k]
            _, integ, dt = k.split("|")[:3]
            ds = f"{100 * (r['std_N'] / ref['std_N'] - 1):+8.2f}" if ref else f"{'':>8}"
            dl = (f"{r['loss_of_contact_pct'] - ref['loss_of_contact_pct']:+7.2f}" if ref
                  else f"{'':>7}")
            print(f"{v:5g} {integ:>15} {float(dt) * 1e3:7.4g} {r['solves_per_ms']:9d} "
                  f"{r['std_N']:7.2f} {ds} {r['loss_of_contact_pct']:7.2f} {dl} "
                  f"{r['max_N']:7.1f} {r['min_N']:7.1f} {r['wall_s']:7.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sdof", action="store_true", help="part 1 only")
    ap.add_argument("--table", action="store_true", help="print the stored runs")
    ap.add_argument("--speeds", type=float, nargs="*", default=[])
    ap.add_argument("--dt", type=float, nargs="+", default=[1e-3, 5e-4, 2.5e-4])
    ap.add_argument("--integrators", nargs="+", default=["trapezoidal", "corrected-mass"])
    ap.add_argument("--no-ref", action="store_true", help="skip the 0.0625 ms reference")
    ap.add_argument("--element-length", type=float, default=0.25, metavar="M",
                    help="catenary.element_length_m of the runs (default 0.25)")
    a = ap.parse_args()
    if a.sdof:
        rows = sdof_table()
        data = load()
        data["sdof"] = rows
        OUT.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
        return
    if a.table:
        table(a.element_length)
        return
    for v in a.speeds:
        jobs = [] if a.no_ref else [("trapezoidal", REF_DT)]
        jobs += [(i, dt) for i in a.integrators for dt in a.dt]
        for integ, dt in jobs:
            key = run_key(v, integ, dt, a.element_length)
            if key in load()["runs"]:
                continue
            row = run_one(v, integ, dt, a.element_length)
            save_merged(key, row)
            print(key, json.dumps(row), flush=True)
    table(a.element_length)


if __name__ == "__main__":
    main()
