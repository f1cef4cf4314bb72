"""Time stepping of the FE catenary with a moving penalty contact.

Integrator: Newmark's average acceleration (trapezoidal) rule, beta = 1/4, gamma = 1/2.
It is unconditionally stable, second-order accurate and adds no numerical damping, so the
energy of the undamped linear system is conserved and the physical (Rayleigh) damping of the
scenario is the only damping.

Its error is a period error: a vibration of angular frequency omega advances by
``2 atan(omega dt/2)`` a step instead of ``omega dt``, so it runs slow by about
``(omega dt)^2/12`` (:func:`frequency_error`). That is what sets the time step, not the
contact or dropper events: ahead of a pantograph at 350 km/h the 20 Hz band the statistics
keep is Doppler-shifted to about 75 Hz in the wire, where 1 ms makes the waves 1.8 % slow,
which acts like a 1 % higher running speed; where the statistics are steep in speed (near
loss of contact, 340-370 km/h) that moved the std by up to 30 %. The default 0.25 ms (16
times less period error) keeps the statistics within about 1 % from 250 to 450 km/h
(docs/results.md, time-step study). HHT-alpha would not help: its period error at a given
step is larger than this rule's, and its damping acts only where the mesh is unresolved.
``integrator="corrected-mass"`` keeps the rule and replaces M by the dispersion-corrected
``M' = M - dt^2/6 (K_T + b K_B)`` (:func:`dispersion_corrected_mass`), which cancels the
period error to leading order at the same cost a step: within 0.34 % (std) and 0.29 points
(loss of contact) of the dt -> 0 limit at 0.5 ms from 250 to 450 km/h, where the rule with
the consistent mass at 0.25 ms is off by up to 1.25 % and 0.58 points
(studies/integrators.py). A scenario's default (``simulation.integrator`` and
``time_step_s`` "auto") is the corrected mass at :func:`auto_time_step_s`; the Stepper's own
default stays the plain rule.

Speed: the effective matrix ``A0 = 4/dt^2 M + 2/dt C + K`` (all droppers taut, no contact)
is assembled and Cholesky-factorised once (banded, half-bandwidth 5 on the main wires alone,
wider where extra wires are: the model's ``half_bandwidth``, catenary_fe/dofmap.py). Everything that
changes from step to step is a low-rank correction applied by the Woodbury identity:

- a slack dropper removes ``k_d g g^T`` (``g = e_m - e_c``); ``A0^-1 g`` of every dropper
  is precomputed on its window only (a few metres, measured once; the slice of the global
  factor, as for the contact below) and stored there, so a dropper going slack or taut
  costs no solve, and the set-up time and memory grow linearly with the line; the
  droppers' Gram matrix ``g_i^T A0^-1 g_j`` is kept only for the droppers inside each
  window; ``n^T A0^-1 g_j`` is read off the contact solve by symmetry;
- the penalty contact adds ``k n n^T`` with ``n`` the shape-function row of the contact
  wire under the pan head; ``A0^-1 n`` decays within metres (length ~ c*dt), so it is
  solved on a window around the head with the slice of the global factor.

The taut/slack state of every dropper and the contact state are found by an active-set
iteration inside the step on the small capacitance system only; the full displacement
vector is formed once per step. Per step, two compiled calls into preallocated arrays
(:mod:`catenary_fe.kernels`): the right-hand side ``f + M r`` and the global banded solve;
then the contacts' window solves and terms, the active set, the state update and the
Newmark pass (:meth:`Stepper._step_compiled`). Without numba, SciPy's sparse product,
LAPACK ``dpbtrs``, BLAS vector passes and :meth:`Stepper._advance_with_sets` do the same.
"""

from __future__ import annotations

import math
from bisect import bisect_left
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.linalg.blas import daxpy, dscal
from scipy.linalg.lapack import dgesv, dpbtrs

from . import kernels
from .errors import InputError, ModelError
from .mesh import DOF_PER_NODE, W_C, W_M
from .model import CatenaryModel, to_banded_upper
from .params import ContactParams

MAX_ACTIVE_SET_ITERATIONS = 30
_ONE = (0,)  # the closed set of a single closed contact
WINDOW_EPS = 1e-16  # relative size below which a column of A0^-1 is taken as zero (round-off)


def frequency_error(f_hz: float, dt_s: float) -> float:
    """Relative frequency error of the trapezoidal rule for a vibration at ``f_hz``:
    ``2 atan(omega dt/2)/(omega dt) - 1``, about ``-(omega dt)^2/12`` (negative: slow)."""
    w = 2.0 * np.pi * f_hz * dt_s
    return float(2.0 * np.arctan(w / 2.0) / w - 1.0) if w > 0 else 0.0


INTEGRATORS = ("trapezoidal", "corrected-mass")
# the largest squared Courant number (T/rho) dt^2/h^2 of a wire for which the corrected mass
# stays positive definite: at k h = pi the Hermite consistent mass's w-w symbol is
# 204/420 rho h and the correction's -(2/3) nu^2 rho h (dispersion_corrected_mass)
MAX_COURANT_SQ = 51.0 / 70.0


# the longest step at which the corrected mass was measured to meet the accuracy target
# (std within 1 %, loss of contact within 0.3 points of the dt -> 0 limit, 250-450 km/h,
# paper scenario: 0.5 ms at 0.25 m elements, 0.25 ms at 0.05 m; docs/results.md section 7,
# studies/integrators.py): the cap of the automatic step (auto_time_step_s)
ACCURATE_STEP_S = 5e-4
MAX_SUBSTEPS = 64  # the automatic step is at least the macro step / 64


def params_courant_sq(cat, dt_s: float) -> dict[str, float]:
    """``nu^2 = (T/rho) dt^2 / h^2`` of each kind of wire of ``cat`` (a CatenaryParams):
    the messenger, the contact wire and, when present, the stitch wires and the auxiliary
    messenger (an overlap's sections have the main wires')."""
    h = cat.element_length_m
    wires = [("messenger", cat.messenger), ("contact wire", cat.contact_wire)]
    if getattr(cat, "stitch", None) is not None:
        wires.append(("stitch wire", cat.stitch))
    if getattr(cat, "auxiliary", None) is not None:
        wires.append(("auxiliary messenger", cat.auxiliary))
    return {k: w.tension_N / w.mass_per_length_kg_m * dt_s**2 / h**2 for k, w in wires}


def corrected_mass_allowed(cat, dt_s: float) -> bool:
    """Whether the corrected mass takes the step ``dt_s`` on ``cat``'s mesh: the Courant
    number below ``sqrt(MAX_COURANT_SQ)`` on every wire (dispersion_corrected_mass)."""
    return all(v < MAX_COURANT_SQ for v in params_courant_sq(cat, dt_s).values())


def auto_time_step_s(cat, macro_step_s: float) -> float:
    """The automatic catenary step: the longest ``macro_step_s / n`` (n = 1, 2, ...) that is
    at most ``ACCURATE_STEP_S`` and that the corrected mass takes on every wire of ``cat``
    (:func:`corrected_mass_allowed`): 0.5 ms at 0.25 m elements under a 1 ms macro step,
    0.25 ms at 0.05 m (the messenger's c dt/h is 0.76 there; 0.333 ms would be 1.01).
    At most ``MAX_SUBSTEPS`` sub-steps: a mesh too fine for that (under about 3 mm at the
    paper's wires) keeps ``macro_step_s / MAX_SUBSTEPS``, and the corrected mass refuses it
    (its integrator then falls back to the trapezoidal rule, orchestrator.scenario)."""
    H = float(macro_step_s)
    n = max(1, math.ceil(H / ACCURATE_STEP_S * (1 - 1e-12)))
    while n < MAX_SUBSTEPS and not corrected_mass_allowed(cat, H / n):
        n += 1
    return H / n


def line_wires(model: CatenaryModel) -> list[tuple[str, object, np.ndarray]]:
    """Every tensioned wire of the line as ``(kind, its WireParams, its w DOF at each of
    its nodes in node order)`` (theta is w + 1), kind one of ``"messenger"``, ``"contact
    wire"``, ``"stitch wire"``, ``"auxiliary messenger"``: the two main wires, then each
    extra wire (catenary_fe/dofmap.py); on a line with an overlap the two sections'
    messengers and contact wires, each one wire across the DOF map (catenary_fe/overlap.py)."""
    cat, mesh = model.params, model.mesh
    if mesh.overlap is not None:
        return [("messenger", cat.messenger, np.asarray(w.w)) if w.name.endswith("messenger")
                else ("contact wire", cat.contact_wire, np.asarray(w.w)) for w in mesh.wires]
    nodes = np.arange(mesh.n_nodes)
    out = [("messenger", cat.messenger, np.asarray(mesh.dof(nodes, W_M))),
           ("contact wire", cat.contact_wire, np.asarray(mesh.dof(nodes, W_C)))]
    if mesh.has_extra_wires:
        kind, extra = (("stitch wire", cat.stitch) if cat.stitch is not None
                       else ("auxiliary messenger", cat.auxiliary))
        out += [(kind, extra, mesh.dofmap.extra_w_dofs(k))
                for k in range(len(mesh.dofmap.extra))]
    return out


def wire_courant_sq(model: CatenaryModel, dt_s: float) -> dict[str, float]:
    """``nu^2 = (T/rho) dt^2 / h^2`` of each kind of wire on the line (:func:`line_wires`:
    the messenger, the contact wire, the stitch wires, the auxiliary messenger)."""
    h = model.mesh.element_length_m
    return {kind: wire.tension_N / wire.mass_per_length_kg_m * dt_s**2 / h**2
            for kind, wire, _ in line_wires(model)}


def dispersion_corrected_mass(model: CatenaryModel, dt_s: float) -> sp.csr_matrix:
    """The mass matrix that cancels the trapezoidal rule's period error to leading order:
    ``M' = M - dt^2/6 (K_T + b K_B)``, with, per wire (every wire of :func:`line_wires`:
    the main wires, stitch wires, the auxiliary messenger, an overlap's wires), ``K_T``
    its tension stiffness on its vertical DOFs as linear elements give it (``T/h`` times
    the second-difference stencil)
    and ``K_B`` its bending stiffness the same way on its rotations (``EI/h`` times the
    stencil on theta = w'), both on all but the wire's end elements, ``b = 1`` unless
    that leaves ``M'`` indefinite (a long step on a short element: 1 ms at 0.25 m, any
    0.05 m mesh), then 0.8 of the largest weight that does not, found by bisection on the
    factorisation of ``M'``; ``b < 1`` leaves part of the bending dispersion uncorrected.

    Why: the rule runs a mode of frequency w at ``2/dt atan(w' dt/2) = w' (1 - (w' dt)^2/12
    + ...)``, where ``w'^2`` is the mode's eigenvalue with the mass used. For a wire wave
    of wave number k, ``rho w^2 = T k^2 + EI k^4``, and the symbols of ``K_T`` and ``K_B``
    are ``T k^2`` and ``EI k^4`` to leading order in k h, so the corrected mass is ``rho (1
    - (w dt)^2/6)`` and ``w' = w (1 + (w dt)^2/12)``: the leading terms cancel, leaving an
    error of fourth order jointly in w dt and k h (``K_T``'s symbol is ``T k^2 (1 -
    (k h)^2/12 + ...)``). ``K_T`` alone is the blend ``M_c + nu^2 (M_lin,c - M_lin,l)`` of
    the linear element's consistent and lumped masses at ``nu^2 = c^2 dt^2/h^2``; blending
    the Hermite element's own lumped mass cannot do it (its frequency error is of order
    (kh)^4, not (kh)^2). ``K_T`` and ``K_B`` are bounded (``4T/h`` and ``4EI/h`` at k h =
    pi), so ``M'`` stays positive definite, and the rule unconditionally stable, while
    ``nu^2 < MAX_COURANT_SQ`` on every wire and ``b`` is kept below its own bound; a
    banded Cholesky factorisation of ``M'`` confirms it. Point masses (clamps, registration
    arms, droppers) and the wires' total mass are unchanged (both stencils annihilate a
    rigid translation); the stencils join the DOFs a wire's own elements join, so the band
    is the model's."""
    nu2 = wire_courant_sq(model, dt_s)
    for name, v in nu2.items():
        if not v < MAX_COURANT_SQ:
            raise ModelError(
                f"simulation.integrator = 'corrected-mass': the {name}'s Courant number "
                f"c dt/h = {np.sqrt(v):.3f} is above {np.sqrt(MAX_COURANT_SQ):.3f}, where the "
                "corrected mass is no longer positive definite; use a shorter "
                "simulation.time_step_s or longer catenary.element_length_m")
    h, n = model.mesh.element_length_m, model.n_dof
    wires = line_wires(model)

    def stencil(kind: int) -> sp.csr_matrix:
        """-dt^2/6 times each wire's T/h (kind 0) or EI/h (kind 1) second-difference
        stencil on its DOFs of that kind, on every element but the wire's two end ones
        (a lone element's w-theta mass coupling leaves an end rotation about a quarter of
        its mass: with the stencil there M' is indefinite even below nu^2 = 51/70; the ends
        are the anchors, outside any evaluation window)."""
        rows, cols, vals = [], [], []
        for _, wire, w_dofs in wires:
            stiff = wire.tension_N if kind == 0 else wire.bending_stiffness
            d = w_dofs + kind
            e0, e1 = d[1:-2], d[2:-1]
            c = np.full(len(e0), -dt_s**2 / 6.0 * stiff / h)
            rows += [e0, e1, e0, e1]
            cols += [e0, e1, e1, e0]
            vals += [c, c, -c, -c]
        return sp.coo_matrix((np.concatenate(vals),
                              (np.concatenate(rows), np.concatenate(cols))),
                             shape=(n, n)).tocsr()

    def positive(A) -> bool:
        try:
            sla.cholesky_banded(to_banded_upper(A, model.half_bandwidth))
        except np.linalg.LinAlgError:
            return False
        return True

    M_T = (model.M + stencil(0)).tocsr()
    if not positive(M_T):
        raise ModelError("simulation.integrator = 'corrected-mass': the corrected mass is not "
                         "positive definite at this step; use a shorter "
                         "simulation.time_step_s or longer catenary.element_length_m")
    # the bending part at the largest weight b <= 1 that keeps M' positive definite,
    # times 0.8 when b < 1 (bisection on the factorisation)
    D_B = stencil(1)
    b = 1.0
    if not positive(M_T + D_B):
        lo, hi = 0.0, 1.0
        for _ in range(12):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if positive(M_T + mid * D_B) else (lo, mid)
        b = 0.8 * lo
    return (M_T + b * D_B).tocsr()


def _support(col: np.ndarray) -> tuple[int, int]:
    """Index range [lo, hi) outside which |col| < WINDOW_EPS * max|col|."""
    big = np.flatnonzero(np.abs(col) > WINDOW_EPS * np.max(np.abs(col)))
    return int(big[0]), int(big[-1]) + 1


@dataclass
class StepperState:
    """Everything needed to repeat a step exactly (see :meth:`Stepper.save`)."""

    k: int
    u: np.ndarray
    q: np.ndarray  # v + 2/dt u
    r: np.ndarray  # Newmark predictor cu*u + cv*v + a
    slack: np.ndarray
    in_contact: bool | np.ndarray  # one contact: a bool; several: one per contact
    contact_force_N: float | np.ndarray  # the same shape
    # a line with an overlap: the heads' expanded contacts ((head, wire) of each) and the
    # number of heads, so that the restored forces fold onto the heads again
    overlap_map: tuple | None = None


def _stacked_rhs_operator(n: int, blocks: list) -> sp.csr_matrix:
    """``[I | B_1 | B_2]`` (n x 3n CSR; a missing block stays empty) for the right-hand side
    ``f + B_1 x_1 + B_2 x_2 = [I | B_1 | B_2] @ [f, x_1, x_2]`` in one sparse product.

    Row i holds the identity's entry, then row i of each block in that block's own CSR
    order, so the product sums ``f_i`` and then each block's terms one after the other,
    exactly as adding each block's product into ``f`` in place does: the same numbers to
    the bit, with SciPy's public ``@``."""
    counts = [np.ones(n, dtype=np.int64)] + [np.diff(B.indptr) for B in blocks]
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(sum(counts), out=indptr[1:])
    data = np.empty(indptr[-1])
    indices = np.empty(indptr[-1], dtype=np.int64)
    at = indptr[:-1].copy()  # where each row's next entry goes
    data[at], indices[at] = 1.0, np.arange(n)
    at += 1
    for k, (B, c) in enumerate(zip(blocks, counts[1:]), start=1):
        rows = np.repeat(np.arange(n), c)
        pos = at[rows] + (np.arange(B.nnz) - B.indptr[rows])
        data[pos], indices[pos] = B.data, B.indices + k * n
        at += c
    return sp.csr_matrix((data, indices, indptr), shape=(n, 3 * n))


def contact_row(h: float, n_el: int, x_m: float) -> tuple[int, np.ndarray]:
    """First DOF index and the 4 shape-function weights of the contact wire at x:
    ``w(x) = vals @ u[row_dofs(first)]``. The same row, transposed, injects a point force
    at x, so reading the wire and loading it can never disagree. The numbering is the
    main wires' alone (``node*4 + which``); on a line with extra wires use
    :func:`line_contact_row`."""
    e = int(x_m // h)
    if e < 0 or x_m > n_el * h * (1 + 1e-12):
        raise ModelError(f"position {x_m:.3f} m is outside the line [0, {n_el * h:g}] m")
    e = min(e, n_el - 1)
    xi = (x_m - e * h) / h
    xi2 = xi * xi
    xi3 = xi2 * xi
    vals = np.array([1 - 3 * xi2 + 2 * xi3, h * (xi - 2 * xi2 + xi3),
                     3 * xi2 - 2 * xi3, h * (xi3 - xi2)])
    return e * DOF_PER_NODE + W_C, vals


def row_dofs(first: int, step: int = DOF_PER_NODE) -> np.ndarray:
    """The 4 DOFs (w, theta of both element nodes) a contact row acts on; ``step`` is the
    number of DOFs of the element's first node (4 unless extra wires are there)."""
    return np.array([first, first + 1, first + step, first + step + 1])


def node_starts(mesh) -> np.ndarray:
    """The first DOF of every node, then the number of DOFs (``n_nodes + 1`` entries):
    ``4 * node`` on the main wires alone, the DOF map's bases with extra wires."""
    if mesh.has_extra_wires:
        return np.append(mesh.dofmap.base, mesh.dofmap.n_dof)
    return np.arange(mesh.n_nodes + 1, dtype=np.int64) * DOF_PER_NODE


def line_contact_row(mesh, x_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The 4 DOFs and shape-function weights of the main contact wire at x on ``mesh``,
    extra wires or not (the pantograph touches the main contact wire):
    ``w(x) = vals @ u[idx]``."""
    first, vals = contact_row(mesh.element_length_m, mesh.n_elements, x_m)
    if not mesh.has_extra_wires:
        return row_dofs(first), vals
    e = first // DOF_PER_NODE
    base = mesh.dofmap.base
    return row_dofs(int(base[e]) + W_C, int(mesh.dofmap.dofs_per_node[e])), vals


class Stepper:
    """Newmark stepper of a :class:`CatenaryModel` with droppers and a penalty contact.

    Parameters
    ----------
    model : the assembled catenary.
    dt_s : time step (s); fixed for the life of the stepper (the matrix is factorised once).
        Its period error, ``frequency_error(f, dt)``, is what the statistics are sensitive
        to: see the module docstring before choosing more than 0.25 ms.
    u0 : initial displacements (m), e.g. the static equilibrium; velocities start at zero
        and accelerations from the equation of motion.
    contact : penalty contact parameters.
    t0_s : time of ``u0``; the time after k steps is ``t0_s + k*dt_s``.
    f0 : external load acting at t0 (N), e.g. the raised pantograph's contact force, so that
        a static state under that load starts with zero acceleration.
    integrator : ``"trapezoidal"`` (the rule with the consistent mass) or
        ``"corrected-mass"`` (the same rule, factor and cost with the dispersion-corrected
        mass of :func:`dispersion_corrected_mass`, whose period error is of fourth order).
    """

    def __init__(self, model: CatenaryModel, dt_s: float, u0: np.ndarray | None = None,
                 contact: ContactParams | None = None, t0_s: float = 0.0,
                 f0: np.ndarray | None = None, integrator: str = "trapezoidal"):
        if integrator not in INTEGRATORS:
            raise ModelError(f"simulation.integrator = {integrator!r}: must be one of "
                             + ", ".join(repr(i) for i in INTEGRATORS))
        self.model = model
        self.integrator = integrator
        self.dt = float(dt_s)
        self.t0 = float(t0_s)
        self.contact = contact or ContactParams()
        n = model.n_dof
        dt = self.dt
        mesh = model.mesh
        self._h = mesh.element_length_m
        self._n_el = mesh.n_elements
        self._row_x, self._row = None, None  # contact_row's last position and row
        # DOF numbering (catenary_fe/dofmap.py): node j's DOFs start at _nstart[j], and the
        # main contact wire's row on element e steps _nstart[e+1] - _nstart[e] DOFs from one
        # node to the next (4 on the main wires alone: node*4 + which, as it always was)
        self._uniform = not mesh.has_extra_wires
        self._nstart = node_starts(mesh)
        self._row_step = DOF_PER_NODE
        self._max_dpn = int(np.max(np.diff(self._nstart)))
        kd = model.half_bandwidth

        alpha = model.mass_damping
        beta = model.stiffness_damping
        beta_d = model.dropper_damping_s  # on every dropper while taut (Woodbury removes it)
        self._stiff_damp = bool(np.any(beta > 0) or beta_d > 0)
        # the mass the rule integrates with: M, or the dispersion-corrected M' (same band,
        # still wire-block-diagonal, so the mass-proportional damping is formed from it)
        self.M = model.M if integrator == "trapezoidal" else \
            dispersion_corrected_mass(model, dt)
        C = self.M.multiply(alpha[:, None]).tocsr()  # M is wire-block-diagonal: M diag(a)
        if self._stiff_damp:
            self._Kb = model.K_wires.multiply(beta[:, None]).tocsr()
            if beta_d > 0:
                self._Kb = (self._Kb + beta_d * (model.K - model.K_wires)).tocsr()
            C = C + self._Kb
        self.C = C
        A0 = (4.0 / dt**2) * self.M + (2.0 / dt) * C + model.K
        try:
            self._cb = sla.cholesky_banded(to_banded_upper(A0, kd))
        except np.linalg.LinAlgError as exc:
            raise ModelError(f"dynamic matrix not positive definite ({exc})") from None
        # the per-step right-hand side, global solve and Newmark update (catenary_fe/
        # kernels.py); without numba, scipy's CSR product, LAPACK dpbtrs and BLAS passes
        self._kern = (kernels.BandedSolver(
            self._cb, to_banded_upper(self.M, kd),
            to_banded_upper(self._Kb, kd) if self._stiff_damp else None)
            if kernels.available() else None)

        # Constant load: gravity plus every dropper taut at zero stretch offset.
        self._pre = model.dropper_pretension_N  # a slack dropper j gives back +pre_j * g_j
        self._f_const = model.f_gravity + model.dropper_preload()
        self._f_point = self._f_const.copy()  # f_const plus a prescribed point force
        self._dm, self._dc = model.dropper_m_dof, model.dropper_c_dof
        nd = model.n_droppers
        if np.any(np.diff(self._dm) < 0):  # the windowed Gram matrix below relies on it
            raise ModelError("the droppers' upper DOFs must not decrease along the line "
                             "(one dropper per node, in node order)")
        # A0^-1 g_j of every dropper, solved and kept only on its window: A0^-1 decays
        # within metres of its source (length ~ c*dt), and outside the window where a
        # column exceeds WINDOW_EPS of its peak lies round-off. Set-up time and memory
        # then grow with the line, not with its square.
        self._zlo, self._zhi = np.empty(nd, dtype=int), np.empty(nd, dtype=int)
        self._zcols: list[np.ndarray] = []
        self._dropper_window_nodes = self._measure_dropper_window()
        for j in range(nd):
            d0, z = self._dropper_solve(j)
            lo, hi = _support(z)
            self._zlo[j], self._zhi[j] = d0 + lo, d0 + hi
            self._zcols.append(z[lo:hi].copy())
        # The droppers' Gram matrix g_i^T Z_j, sparse: column j holds only the droppers i
        # inside Z_j's window (a contiguous run, the droppers being sorted along the line).
        self._glo = np.searchsorted(self._dm, self._zlo)
        self._ghi = np.searchsorted(self._dm, self._zhi)
        self._gcols: list[np.ndarray] = []
        for j in range(nd):
            i0, i1 = self._glo[j], self._ghi[j]
            lo, z = self._zlo[j], self._zcols[j]
            m_in = self._dm[i0:i1] - lo  # DOFs outside the kept support read as zero
            c_in = self._dc[i0:i1] - lo
            zm = np.where((m_in >= 0) & (m_in < len(z)), z[np.clip(m_in, 0, len(z) - 1)], 0.0)
            zc = np.where((c_in >= 0) & (c_in < len(z)), z[np.clip(c_in, 0, len(z) - 1)], 0.0)
            self._gcols.append(zm - zc)
        self._dm_list = self._dm.tolist()
        self._kd = model.dropper_stiffness_N_m
        # a slack dropper leaves A0 with its stiffness and its damping 2/dt*beta_d*k_d, and
        # the load with its damping force beta_d*k_d*g^T q (see _advance_with_sets)
        self._bkd = beta_d * self._kd
        self._kd_eff = self._kd * (1.0 + 2.0 * beta_d / dt)
        self._E_minus_l = model.reference_gap - model.dropper_length_m
        # a line whose contact wire is not level (catenary_fe/line.py): the heads come in
        # heights from the nominal level, the wire's DOFs are displacements from its
        # reference line, so each head is moved into the wire's frame (_shift_heads)
        self._ref = model.contact_reference_m
        if self._ref is not None and self.contact.damping_N_s_m > 0:
            raise InputError("contact.damping_N_s_m: a contact damping on a line whose "
                             "contact wire height changes (catenary.spans contact_height_m) "
                             "is not supported yet (it needs the head's speed along the "
                             "slope); set it to 0")
        self._zs = [0.0]  # the heads in the wire's frame (reused)
        # two tension sections with an overlap (catenary_fe/overlap.py): each head meets
        # every contact wire present under it, one penalty contact on each (_expand_heads)
        self._cw = model.contact_wires
        self._ex_rows: list = []  # the expanded contacts' ((first, vals), step)
        self._ex_map: list = []  # (head, wire) of each expanded contact
        self._n_heads = 1
        self._Fhead = [0.0]
        self.last_wire_forces = np.zeros((1, 0 if self._cw is None else len(self._cw)))
        if self._cw is not None and self.contact.damping_N_s_m > 0:
            raise InputError("contact.damping_N_s_m: a contact damping on a line with an "
                             "overlap (catenary.overlap) is not supported yet (the raised "
                             "wire's penetration rate needs the head's speed along its "
                             "slope); set it to 0")
        self._contact_window_nodes = self._measure_contact_window()
        self._n_nodes = mesh.n_nodes
        if self._kern is not None:  # the droppers' data packed for the compiled step
            self._kdata = kernels.DropperData(
                self._dm, self._dc, self._pre, self._bkd, self._kd_eff,
                np.broadcast_to(self._E_minus_l, (nd,)), self._glo, self._ghi,
                self._gcols, self._zlo, self._zhi, self._zcols)

        # Newmark coefficients folded with the mass-proportional damping (per DOF):
        # b = M r + f with r = cu*u + cv*v + a. The state kept is (u, q, r) with
        # q = v + 2/dt u; the trapezoidal rule then gives recurrences that need neither a
        # nor u_n:  q1 = 4/dt u1 - q0,  r1 = 4/dt q1 - r0 + (4 alpha/dt) u1.
        self._cu = 4.0 / dt**2 + (2.0 / dt) * alpha
        self._cv = 4.0 / dt + alpha
        self._ca = (4.0 / dt) * alpha
        self._mass_damp = bool(np.any(alpha != 0))
        # work arrays (no allocation of n-vectors in the hot loop beyond the sparse product)
        if self._kern is None:
            # b = f + M r (+ C_K q) as one product [I | M | C_K] @ [f, r, q]; r and q are
            # views into that vector, so the state is in place without a copy per step
            self._rhs_op = _stacked_rhs_operator(
                n, [self.M.tocsr()] + ([self._Kb] if self._stiff_damp else []))
            self._rhs_in = np.empty(3 * n)
            self._rhs_in[:n] = self._f_const
            self._r, self._q = self._rhs_in[n:2 * n], self._rhs_in[2 * n:]
        else:
            self._r, self._q = np.empty(n), np.empty(n)
        self._tmp = np.empty(n)
        self._spare = np.empty(n)

        self.k = 0
        self.u = np.zeros(n) if u0 is None else np.array(u0, dtype=float)
        np.multiply(2.0 / dt, self.u, out=self._q)  # v = 0 at the start
        self.slack = self.model.dropper_stretch(self.u) <= 0.0
        self._nc = -1
        self._set_contacts(0)
        self._x1, self._z1, self._v1, self._g1 = [0.0], [0.0], [0.0], [0.0]  # step()'s one
        self._r[:] = self._cu * self.u + self._initial_acceleration(f0)
        self.last_contact_force = 0.0
        self.last_active_set_iterations = 0
        self.active_set_failures = 0  # steps whose dropper/contact sets did not settle

    # ------------------------------------------------------------------ basics
    @property
    def t(self) -> float:
        return self.t0 + self.k * self.dt

    def _solve(self, b: np.ndarray) -> np.ndarray:
        x, info = dpbtrs(self._cb, b, lower=0)
        if info != 0:
            raise ModelError(f"banded solve failed (LAPACK info {info})")
        return x

    def _initial_acceleration(self, f0: np.ndarray | None) -> np.ndarray:
        from scipy.sparse.linalg import splu

        f = self.model.f_gravity + self._dropper_forces_vector(self.u)
        if f0 is not None:
            f = f + f0
        res = f - self.model.K_wires @ self.u  # at rest: no damping force
        return splu(self.M.tocsc()).solve(res)

    def _dropper_forces_vector(self, u: np.ndarray) -> np.ndarray:
        """Generalised forces of the droppers on the wires (tension pulls them together)."""
        T = self.model.dropper_force(u)
        f = np.zeros(self.model.n_dof)
        np.add.at(f, self._dm, -T)
        np.add.at(f, self._dc, T)
        return f

    def _measure_contact_window(self) -> int:
        """Half-width (nodes) of the window on which ``A0^-1 n`` is solved locally.

        Measured from full solves at a mid-span point, at a dropper and at a support of the
        middle span, with a 25 % margin; if the window would cover a large part of the
        line, every contact solve is global instead (returns 0)."""
        mesh = self.model.mesh
        if self.model.params.spans:  # the middle span's own support and length
            k = mesh.n_spans // 2
            mid = mesh.support_nodes[k] * self._h
            span = (mesh.support_nodes[k + 1] - mesh.support_nodes[k]) * self._h
        else:
            mid, span = mesh.n_spans // 2 * mesh.span_m, mesh.span_m
        x_drop = mesh.dropper_nodes[mesh.dropper_span == mesh.n_spans // 2][0] * self._h
        width = 0
        for x in (mid + 0.37 * span, x_drop + 0.3 * self._h, mid + 0.3 * self._h):
            first, vals = self.contact_row(min(x, self._n_el * self._h))
            b = np.zeros(self.model.n_dof)
            b[self._idx(first)] = vals
            lo, hi = _support(self._solve(b))
            node = self._node(first)
            width = max(width, node - self._node(lo), self._node(hi - 1) - node)
        width = int(np.ceil(1.25 * width)) + 2
        return 0 if 2 * width > mesh.n_nodes // 4 else width

    def _measure_dropper_window(self) -> int:
        """Half-width (nodes) of the window on which each ``A0^-1 g_j`` is solved locally.

        Measured, as :meth:`_measure_contact_window` does, from full solves of the droppers
        of the middle span (their support above WINDOW_EPS of the peak), with a 25 %
        margin; 0 (every column solved on the whole line) if the window would cover a large
        part of the line."""
        mesh = self.model.mesh
        mid = np.flatnonzero(mesh.dropper_span == mesh.n_spans // 2)
        width = 0
        for j in mid:
            b = np.zeros(self.model.n_dof)
            b[self._dm[j]], b[self._dc[j]] = 1.0, -1.0
            lo, hi = _support(self._solve(b))
            node = self._node(self._dm[j])
            width = max(width, node - self._node(lo), self._node(hi - 1) - node)
        width = int(np.ceil(1.25 * width)) + 2
        return 0 if 2 * width > mesh.n_nodes // 4 else width

    def _dropper_solve(self, j: int) -> tuple[int, np.ndarray]:
        """``A0^-1 g_j`` on dropper j's window (d0, values on d0:d0+len)."""
        W = self._dropper_window_nodes
        node = self._node(self._dm[j])
        if W == 0:
            d0, d1 = 0, self.model.n_dof
        else:
            d0 = int(self._nstart[max(0, node - W)])
            d1 = int(self._nstart[min(self.model.mesh.n_nodes, node + 1 + W)])
        rhs = np.zeros(d1 - d0)
        rhs[self._dm[j] - d0], rhs[self._dc[j] - d0] = 1.0, -1.0
        # the slice of the global factor, as in _contact_solve: forward sweep exact,
        # backward sweep drops only what lies below round-off beyond the window
        z, info = dpbtrs(self._cb[:, d0:d1], rhs, lower=0, overwrite_b=1)
        if info != 0:
            raise ModelError(f"local dropper solve failed (LAPACK info {info})")
        return d0, z

    def _contact_solve(self, first: int, nvals: np.ndarray, step: int | None = None
                       ) -> tuple[int, np.ndarray]:
        """``A0^-1 n`` on the window around the contact (d0, values on d0:d0+len)."""
        W = self._contact_window_nodes
        n_nodes = self.model.mesh.n_nodes
        node = self._node(first)
        if W == 0:
            d0, d1 = 0, self.model.n_dof
        else:
            d0 = int(self._nstart[max(0, node - W)])
            d1 = int(self._nstart[min(n_nodes, node + 2 + W)])
        rhs = np.zeros(d1 - d0)
        rhs[self._idx(first, step) - d0] = nvals
        if W == 0:
            return 0, self._solve(rhs)
        # The slice of the global factor U (A0 = U^T U) is exact for the forward sweep
        # (the load is zero before the window) and, for the backward sweep, drops only
        # what lies below round-off beyond the window: no factorisation per step.
        z, info = dpbtrs(self._cb[:, d0:d1], rhs, lower=0, overwrite_b=1)
        if info != 0:
            raise ModelError(f"local contact solve failed (LAPACK info {info})")
        return d0, z

    # ------------------------------------------------------------------ dropper columns
    def _gz_cols(self, S: np.ndarray) -> np.ndarray:
        """The droppers' Gram columns ``g_i^T A0^-1 g_j`` for every dropper i and each j in
        ``S`` (dense, n_droppers x len(S); zero where the windows do not overlap)."""
        out = np.zeros((len(self._gcols), len(S)))
        for c, j in enumerate(S):
            out[self._glo[j]:self._ghi[j], c] = self._gcols[j]
        return out

    def _add_dropper_columns(self, u: np.ndarray, S: np.ndarray, coef: np.ndarray) -> None:
        """``u += sum_j coef_j A0^-1 g_j`` over the droppers j in ``S``, each on its window."""
        for j, cj in zip(S, coef):
            u[self._zlo[j]:self._zhi[j]] += cj * self._zcols[j]

    # ------------------------------------------------------------------ contact row
    def contact_row(self, x_m: float) -> tuple[int, np.ndarray]:
        """See :func:`contact_row`, on this stepper's DOF numbering: the main contact wire's
        first DOF on the element under x and the 4 weights; its DOFs are
        ``self._idx(first)``. The last row is kept, so that the recorder's read at the
        step's own position does not form it again."""
        if x_m != self._row_x:
            self._row, self._row_step = self._row_at(x_m)
            self._row_x = x_m
        return self._row

    def _row_at(self, x_m: float) -> tuple[tuple[int, np.ndarray], int]:
        """``((first, vals), step)``: the contact row at x and its node-to-node step."""
        row = contact_row(self._h, self._n_el, x_m)
        if self._uniform:
            return row, DOF_PER_NODE
        e = row[0] // DOF_PER_NODE
        d = self._nstart
        return (int(d[e]) + W_C, row[1]), int(d[e + 1] - d[e])

    def _node(self, dof) -> int:
        """The node DOF ``dof`` belongs to."""
        if self._uniform:
            return int(dof) // DOF_PER_NODE
        return int(np.searchsorted(self._nstart, dof, side="right")) - 1

    def _idx(self, first: int, step: int | None = None) -> np.ndarray:
        """The 4 DOFs of the contact row starting at ``first`` (the last row's step unless
        given)."""
        return row_dofs(first, self._row_step if step is None else step)

    def wire_z(self, x_m: float) -> float:
        """Contact-wire height (m) at x, now (the recorder's per-step read): its displacement,
        plus its reference height where the line's contact wire is not level."""
        if self._cw is not None:
            return self._lowest_wire(x_m)[0]
        first, vals = self.contact_row(x_m)
        u = self.u
        p = self._row_step
        z = float(vals[0] * u[first] + vals[1] * u[first + 1]
                  + vals[2] * u[first + p] + vals[3] * u[first + p + 1])
        return z if self._ref is None else z + self.reference_z(x_m)

    def wire_at(self, x_m: float) -> tuple[float, float]:
        """Contact-wire height (m, as :meth:`wire_z`) and velocity (m/s) at x, now."""
        if self._cw is not None:
            return self._lowest_wire(x_m)
        first, vals = self.contact_row(x_m)
        z, v = self._wire_on_row(self._idx(first), vals)
        return (z, v) if self._ref is None else (z + self.reference_z(x_m), v)

    def contact_wires_at(self, x_m: float) -> list[tuple[int, float, float]]:
        """On a line with an overlap: ``(wire, height, velocity)`` of every contact wire
        present at x (its height its reference height plus its displacement)."""
        h, n_el = self._h, self._n_el
        e = min(max(int(x_m // h), 0), n_el - 1)
        out = []
        for k, (lo, hi, w, r) in enumerate(self._cw):
            if not lo <= e < hi:
                continue
            _, vals = contact_row(h, n_el, x_m)
            j = e - lo
            xi = (x_m - e * h) / h
            z, v = self._wire_on_row(row_dofs(int(w[j]), int(w[j + 1] - w[j])), vals)
            out.append((k, z + float(r[j] + xi * (r[j + 1] - r[j])), v))
        return out

    def _lowest_wire(self, x_m: float) -> tuple[float, float]:
        """Height and velocity of the lowest contact wire at x (the one a head meets
        first) on a line with an overlap."""
        _, z, v = min(self.contact_wires_at(x_m), key=lambda t: t[1])
        return z, v

    def reference_z(self, x_m: float) -> float:
        """The contact wire's reference height at x (m; 0 on a level line): straight between
        nodes, as it is between the supports."""
        r = self._ref
        if r is None:
            return 0.0
        e = min(max(int(x_m // self._h), 0), self._n_el - 1)
        xi = (x_m - e * self._h) / self._h
        return float(r[e] + xi * (r[e + 1] - r[e]))

    def _shift_heads(self, xs, z_heads):
        """The heads' heights in the wire's frame (their height minus the reference height
        under them); the heads themselves where the line is level."""
        if self._ref is None:
            return z_heads
        zs = self._zs
        if len(zs) != len(xs):
            zs = self._zs = [0.0] * len(xs)
        for i in range(len(xs)):
            zs[i] = z_heads[i] - self.reference_z(xs[i])
        return zs

    def _wire_on_row(self, idx: np.ndarray, vals: np.ndarray) -> tuple[float, float]:
        u = self.u[idx]
        return float(vals @ u), float(vals @ (self._q[idx] - (2.0 / self.dt) * u))

    # ------------------------------------------------------------------ stepping
    def _free_solve(self, force_idx: np.ndarray | None = None,
                    force_vals: np.ndarray | None = None) -> np.ndarray:
        """``y0 = A0^-1 b``: the step's right-hand side (constant load, Newmark predictor,
        stiffness-proportional damping, an optional prescribed point force ``force_vals`` on
        the DOFs ``force_idx``) and its one global banded solve. Shared by :meth:`step` and
        :meth:`step_contacts` (the block the contact logic builds on and never changes)."""
        kern = self._kern
        if kern is not None:  # y0 = A0^-1 (f + M r (+ C_K q)), one fused kernel
            b = self._spare  # becomes u_{n+1}; the old u_n becomes the next spare
            f = self._f_const
            if force_idx is not None:  # joins the load for this step only (restored exactly)
                f = self._f_point
                saved = f[force_idx]
                f[force_idx] += force_vals
            y0 = kern.rhs_solve(f, self._r, self._q, b)
            if force_idx is not None:
                f[force_idx] = saved
            return y0
        b = self._rhs_op @ self._rhs_in  # f + M r (+ C_K q), C_K (2/dt u + v) = C_K q
        if force_idx is not None:
            b[force_idx] += force_vals
        y0, info = dpbtrs(self._cb, b, lower=0, overwrite_b=1)
        if info != 0:
            raise ModelError(f"banded solve failed (LAPACK info {info})")
        return y0

    def step(self, x_m: float | None = None, z_head: float | None = None,
             v_head: float = 0.0, force_N: float | None = None,
             head_compliance_m_N: float = 0.0) -> float:
        """Advance one time step to ``t + dt``.

        Either a penalty contact with the pan head at ``z_head`` (m, same vertical
        coordinate as the wire) moving with ``v_head`` (m/s) at position ``x_m`` at the
        end of the step, or a prescribed upward point force ``force_N`` at ``x_m``, or
        neither (free vibration). Returns the contact (or applied) force at the end of
        the step, compressive positive (N).

        ``head_compliance_m_N`` couples a pantograph monolithically: the head then sits at
        ``z_head - g*F`` at the end of the step (``z_head``, ``v_head`` being its motion
        without contact force, g its Newmark compliance under the same rule), so the
        contact force and both structures are solved together in this step.

        The contact case is :meth:`step_contacts` with one contact (the same code).
        """
        if x_m is not None and z_head is not None:
            if self._ref is not None:
                z_head = z_head - self.reference_z(x_m)
            self._x1[0], self._z1[0], self._v1[0], self._g1[0] = (x_m, z_head, v_head,
                                                                  head_compliance_m_N)
            self._step_contacts(self._x1, self._z1, self._v1, self._g1)
            return self.last_contact_force
        if x_m is not None and force_N is not None:
            first, nvals = self.contact_row(x_m)
            y0 = self._free_solve(self._idx(first), force_N * nvals)
        else:
            y0 = self._free_solve()
        self._set_contacts(0)
        if self._kern is not None:
            self._advance_compiled(y0)
        else:
            self._advance_with_sets(y0)
        F = 0.0 if force_N is None else float(force_N)
        self.last_contact_force = F
        self.k += 1
        return F

    def step_contacts(self, xs, z_heads, v_heads, compliances=None) -> np.ndarray:
        """Advance one time step with several penalty contacts: pan head i at ``z_heads[i]``
        (m) moving with ``v_heads[i]`` (m/s) at ``xs[i]`` at the end of the step, its
        monolithic head compliance ``compliances[i]`` (m/N, or None: all 0; see
        :meth:`step`). Returns the contact forces, one per contact, compressive positive
        (N; a new array).

        All contacts and all droppers are solved together in this step: the capacitance
        system of the Woodbury update has a row per slack dropper and per closed contact;
        two contacts are coupled by ``n_i^T A0^-1 n_j``, read off the overlap of their
        solve windows (zero when the windows do not overlap, i.e. contacts more than a
        window apart interact only through the waves the global solve carries)."""
        self._step_contacts(xs, self._shift_heads(xs, z_heads), v_heads, compliances)
        return np.array(self._Fout if self._cw is None else self._Fhead)

    def _set_contacts(self, nc: int) -> None:
        """Per-contact work arrays for ``nc`` contacts (reallocated only when nc changes;
        a new number of contacts starts with every contact open)."""
        if nc == self._nc:
            return
        nd = self.model.n_droppers
        # the per-contact scalars are Python lists: with one or two contacts, float
        # arithmetic on list items costs a fraction of NumPy's per-call overhead
        self._nc = nc
        self._closed = [False] * nc
        self._Fout = [0.0] * nc
        self._Zd = np.zeros((nc, nd))  # g_j^T A0^-1 n_i (row i)
        self._nz = [[0.0] * nc for _ in range(nc)]  # n_i^T A0^-1 n_j
        self._ny0 = [0.0] * nc
        self._keff = [0.0] * nc
        self._F0 = [0.0] * nc
        self._cfirst = [0] * nc
        self._cidx: list = [None] * nc
        self._cvals: list = [None] * nc
        self._cwin: list = [None] * nc  # (d0, A0^-1 n on d0:d0+len)
        if self._kern is not None:  # the same per contact, as arrays (_step_compiled)
            W = self._contact_window_nodes
            L = (2 * W + 2) * self._max_dpn if W else self.model.n_dof
            self._ka = kernels.contact_arrays(nc, L)

    def _expand_heads(self, xs, z_heads, v_heads, compliances):
        """One contact per head and contact wire present under it (a line with an overlap):
        the expanded lists, each contact's row on its own wire (``_ex_rows``) and its
        (head, wire) (``_ex_map``); each head moved into its wire's frame (its height minus
        the wire's reference height there)."""
        h, n_el = self._h, self._n_el
        ex_x, ex_z, ex_v, ex_g = [], [], [], []
        rows, emap = [], []
        for i in range(len(xs)):
            x = xs[i]
            e = min(int(x // h), n_el - 1)
            g = compliances[i] if compliances is not None else 0.0
            for k, (lo, hi, w, r) in enumerate(self._cw):
                if not lo <= e < hi:
                    continue
                _, vals = contact_row(h, n_el, x)
                j = e - lo
                xi = (x - e * h) / h
                rows.append(((int(w[j]), vals), int(w[j + 1] - w[j])))
                emap.append((i, k))
                ex_x.append(x)
                ex_z.append(z_heads[i] - float(r[j] + xi * (r[j + 1] - r[j])))
                ex_v.append(v_heads[i])
                ex_g.append(g)
            if g and sum(1 for m in emap if m[0] == i) > 1:
                raise ModelError("a head compliance (the monolithic coupling) with two "
                                 "contact wires under one head (catenary.overlap) is not "
                                 "supported yet: the head couples the two contacts; run "
                                 "the co-simulation")
        self._ex_rows, self._ex_map, self._n_heads = rows, emap, len(xs)
        return ex_x, ex_z, ex_v, (ex_g if compliances is not None else None)

    def _fold_heads(self) -> None:
        """Each head's force, the sum over its wires (``_Fhead``), and each wire's
        (``last_wire_forces``, heads x wires), from the expanded contacts' forces."""
        wf = np.zeros((self._n_heads, len(self._cw)))
        for (i, k), F in zip(self._ex_map, self._Fout):
            wf[i, k] = F
        self.last_wire_forces = wf
        self._Fhead = wf.sum(axis=1).tolist()
        self.last_contact_force = float(self._Fhead[0])

    def _step_contacts(self, xs, z_heads, v_heads, compliances) -> None:
        if self._cw is not None:
            xs, z_heads, v_heads, compliances = self._expand_heads(xs, z_heads, v_heads,
                                                                   compliances)
        nc = len(xs)
        self._set_contacts(nc)
        y0 = self._free_solve()
        if self._kern is not None:
            self._step_compiled(y0, xs, z_heads, v_heads, compliances)
            if self._cw is not None:
                self._fold_heads()
            return
        dt = self.dt
        kc, cc = self.contact.stiffness_N_m, self.contact.damping_N_s_m
        dm, dc = self._dm, self._dc
        Zd, nz = self._Zd, self._nz
        for i in range(nc):
            if self._cw is not None:  # its own wire's row (_expand_heads)
                (first, nvals), step = self._ex_rows[i]
            elif i == 0:
                first, nvals = self.contact_row(xs[0])
                step = self._row_step
            else:
                (first, nvals), step = self._row_at(xs[i])
            idx = self._idx(first, step)
            d0, z = self._contact_solve(first, nvals, step)
            k_eff = kc + 2.0 * cc / dt
            nu_n, nv_n = self._wire_on_row(idx, nvals)  # the wire under head i, at t_n
            F0 = kc * z_heads[i] + cc * v_heads[i] + cc * (2.0 / dt * nu_n + nv_n)
            g = compliances[i] if compliances is not None else 0.0
            if g:
                # F = F0 - k_eff*(n.u) - k_eff*g*F  =>  scale both by 1/(1 + k_eff*g)
                scale = 1.0 / (1.0 + k_eff * g)
                F0 *= scale
                k_eff *= scale
            self._keff[i], self._F0[i] = k_eff, F0
            self._cfirst[i], self._cidx[i], self._cvals[i] = first, idx, nvals
            self._cwin[i] = (d0, z)
            d1 = d0 + len(z)
            lo = bisect_left(self._dm_list, d0)  # droppers inside the window
            hi = bisect_left(self._dm_list, d1, lo)
            z_d = Zd[i]
            z_d[:] = 0.0
            z_d[lo:hi] = z[dm[lo:hi] - d0] - z[dc[lo:hi] - d0]  # g^T z
            nz[i][i] = float(nvals @ z[idx - d0])
            self._ny0[i] = float(nvals @ y0[idx])
        for i in range(nc if nc > 1 else 0):  # contact-contact terms: windows' overlap
            idx, nvals = self._cidx[i], self._cvals[i]
            for j in range(nc):
                if j != i:
                    d0, z = self._cwin[j]
                    inside = idx[0] >= d0 and idx[3] < d0 + len(z)
                    nz[i][j] = float(nvals @ z[idx - d0]) if inside else 0.0
        self._advance_with_sets(y0)
        self.last_contact_force = float(self._Fout[0]) if nc else 0.0
        if self._cw is not None:
            self._fold_heads()
        self.k += 1

    def _step_compiled(self, y0, xs, z_heads, v_heads, compliances) -> None:
        """:meth:`_step_contacts` after the free solve in one compiled call
        (:func:`catenary_fe.kernels.contacts_step`: the window solves, the contact terms,
        the active set, the state update and the Newmark pass; the same arithmetic)."""
        nc = len(xs)
        W = self._contact_window_nodes
        ka = self._ka
        firsts, vals, cd0, clen = ka["firsts"], ka["vals"], ka["cd0"], ka["clen"]
        zh, vh, gh, closed = ka["zh"], ka["vh"], ka["gh"], ka["closed"]
        steps = ka["steps"]
        for i in range(nc):
            if self._cw is not None:  # its own wire's row (_expand_heads)
                (first, nvals), step = self._ex_rows[i]
            elif i == 0:
                first, nvals = self.contact_row(xs[0])
                step = self._row_step
            else:
                (first, nvals), step = self._row_at(xs[i])
            if W and self._uniform:  # the window of _contact_solve
                node = first // DOF_PER_NODE
                d0 = max(0, node - W) * DOF_PER_NODE
                d1 = min(self._n_nodes, node + 2 + W) * DOF_PER_NODE
            elif W:
                node = self._node(first)
                d0 = int(self._nstart[max(0, node - W)])
                d1 = int(self._nstart[min(self._n_nodes, node + 2 + W)])
            else:
                d0, d1 = 0, self.model.n_dof
            firsts[i], vals[i], cd0[i], clen[i] = first, nvals, d0, d1 - d0
            steps[i] = step
            zh[i], vh[i] = z_heads[i], v_heads[i]
            gh[i] = compliances[i] if compliances is not None else 0.0
            closed[i] = self._closed[i]
        self._advance_compiled(y0, contacts=(xs, self.contact))
        self.last_contact_force = self._Fout[0] if nc else 0.0
        self.k += 1

    def _advance_compiled(self, y0, contacts=None) -> None:
        """:meth:`_advance_with_sets` compiled, after the contacts' terms when ``contacts``
        is given (the arrays of ``_ka`` filled by :meth:`_step_compiled`), for no contact
        otherwise."""
        ka = self._ka
        ca = self._ca if self._mass_damp else None
        try:
            if contacts is None:
                kernels.active_set(y0, self._q, self._r, ka, self._Zd, self._kdata,
                                   self.slack, ca, 4.0 / self.dt, MAX_ACTIVE_SET_ITERATIONS)
            else:
                kernels.contacts_step(self._kern, y0, self.u, self._q, self._r, ka,
                                      contacts[1], self.dt, self._Zd, self._kdata,
                                      self.slack, ca, MAX_ACTIVE_SET_ITERATIONS)
        except np.linalg.LinAlgError as exc:
            raise ModelError(f"singular dropper/contact update ({exc})") from None
        info = ka["info"]
        if info[0]:  # the sets cycled: the last sets tried are kept
            self.active_set_failures += 1
        self.last_active_set_iterations = int(info[1])
        self._closed = ka["closed"].tolist()
        self._Fout = ka["F"].tolist()
        self.u, self._spare = y0, self.u

    def _advance_with_sets(self, y0) -> None:
        """Active-set iteration on the small Woodbury system, then the state update.

        ``y0 = A0^-1 b``; the contacts set up by :meth:`_step_contacts` (none after
        ``_set_contacts(0)``) hold ``A0^-1 n_i`` on their windows. Only dropper rows and the
        contact rows of the solution are formed while the sets settle; the full vector is
        formed once at the end. The common case, no slack dropper and at most one closed
        contact, is a rank-0 or rank-1 update done without a matrix."""
        pre = self._pre
        dm, dc = self._dm, self._dc
        y0_d = y0[dm]
        y0_d -= y0[dc]  # g^T y0 for every dropper
        nc = self._nc
        Zd, nz, ny0, keff, F0 = self._Zd, self._nz, self._ny0, self._keff, self._F0
        rc = range(nc)
        slack = self.slack
        closed = self._closed
        ns, coef, S, C, c1 = 0, None, None, (), 0.0
        one = nc == 1  # the common case, without building lists
        for it in range(1, MAX_ACTIVE_SET_ITERATIONS + 1):
            C = (_ONE if closed[0] else ()) if one else [i for i in rc if closed[i]]
            ncl = len(C)
            if ncl <= 1 and not slack.any():
                ns, coef = 0, None
                if ncl:  # rank one: c = n^T ybar / (n^T z + 1/k)
                    a = C[0]
                    F0a = F0[a]
                    if one:
                        yb = ny0[0] + F0a * nz[0][0]
                        c1 = yb / (nz[0][0] + 1.0 / keff[0])
                        F = [F0[0] - keff[0] * (yb - nz[0][0] * c1)]
                    else:
                        ybar_n = [ny0[i] + F0a * nz[i][a] for i in rc]
                        c1 = ybar_n[a] / (nz[a][a] + 1.0 / keff[a])
                        F = [F0[i] - keff[i] * (ybar_n[i] - nz[i][a] * c1) for i in rc]
                    u_d = y0_d + (F0a - c1) * Zd[a]
                else:
                    u_d = y0_d
                    F = [F0[0] - keff[0] * ny0[0]] if one else \
                        [F0[i] - keff[i] * ny0[i] for i in rc]
            else:
                S = np.flatnonzero(slack)
                ns = len(S)
                m = ns + ncl
                GZ_S = self._gz_cols(S)
                pre_S = pre[S]
                if self._bkd:  # a slack dropper also gives back its damping force
                    q = self._q
                    pre_S = pre_S - self._bkd * (q[dm[S]] - q[dc[S]])
                ybar_d = y0_d + GZ_S @ pre_S
                ybar_n = [ny0[i] + Zd[i, S] @ pre_S for i in rc]
                for a in C:
                    ybar_d += F0[a] * Zd[a]
                    for i in rc:
                        ybar_n[i] += F0[a] * nz[i][a]
                Cm = np.empty((m, m))
                UtY = np.empty(m)
                Cm[:ns, :ns] = GZ_S[S]
                Cm[np.arange(ns), np.arange(ns)] -= 1.0 / self._kd_eff
                UtY[:ns] = ybar_d[S]
                for p, a in enumerate(C):
                    Cm[:ns, ns + p] = Zd[a, S]
                    Cm[ns + p, :ns] = Zd[a, S]
                    for r, b in enumerate(C):
                        Cm[ns + p, ns + r] = nz[a][b]
                    Cm[ns + p, ns + p] += 1.0 / keff[a]
                    UtY[ns + p] = ybar_n[a]
                # LAPACK directly: np.linalg.solve costs ~20 us of overhead on a 3x3
                _, _, coef, info = dgesv(Cm, UtY, overwrite_a=1, overwrite_b=1)
                if info != 0:
                    raise ModelError(f"singular dropper/contact update (LAPACK info {info})")
                u_d = ybar_d - GZ_S @ coef[:ns]
                for p, a in enumerate(C):
                    u_d -= Zd[a] * coef[ns + p]
                F = [0.0] * nc
                for i in rc:  # with or without its contact row active
                    nu = ybar_n[i] - Zd[i, S] @ coef[:ns]
                    for p, a in enumerate(C):
                        nu -= nz[i][a] * coef[ns + p]
                    F[i] = F0[i] - keff[i] * nu
            new_slack = self._E_minus_l + u_d <= 0.0
            new_closed = [F[0] > 0.0] if one else [f > 0.0 for f in F]
            if new_closed == closed and not (new_slack ^ slack).any():
                break
            if it == MAX_ACTIVE_SET_ITERATIONS:
                # The sets cycle: keep the solution of the last sets tried (it is consistent
                # with them) and count the step, rather than mixing two sets.
                self.active_set_failures += 1
                break
            slack, closed = new_slack, new_closed
        self.last_active_set_iterations = it
        # form the full new displacement once: y0 + windowed corrections
        u_new = y0
        if ns:
            self._add_dropper_columns(u_new, S, pre_S - coef[:ns])
        for p, a in enumerate(C):
            c_a = coef[ns + p] if coef is not None else c1
            d0, z = self._cwin[a]
            u_new[d0:d0 + len(z)] += (F0[a] - c_a) * z
        self._Fout = ([float(F[0]) if closed[0] else 0.0] if one else
                      [float(F[i]) if closed[i] else 0.0 for i in rc])
        self.slack, self._closed = slack, closed
        # Newmark: q1 = 4/dt u1 - q0 ; r1 = 4/dt q1 - r0 + (4 alpha/dt) u1
        dt = self.dt
        q, r = self._q, self._r
        if self._kern is not None:  # one pass
            kernels.newmark_update(u_new, q, r, 4.0 / dt, self._ca if self._mass_damp else None)
        else:
            dscal(-1.0, q)
            daxpy(u_new, q, a=4.0 / dt)
            dscal(-1.0, r)
            daxpy(q, r, a=4.0 / dt)
            if self._mass_damp:
                np.multiply(self._ca, u_new, out=self._tmp)
                daxpy(self._tmp, r)
        self.u, self._spare = u_new, self.u

    @property
    def v(self) -> np.ndarray:
        """Velocities (m/s): v = q - 2/dt u."""
        return self._q - (2.0 / self.dt) * self.u

    @property
    def a(self) -> np.ndarray:
        """Accelerations (m/s^2), recovered from the Newmark predictor."""
        return self._r - self._cu * self.u - self._cv * self.v

    # ------------------------------------------------------------------ state
    @property
    def in_contact(self) -> bool:
        """Whether any contact is closed (see :attr:`contacts_closed` for each)."""
        return any(self._closed)

    @property
    def contacts_closed(self) -> np.ndarray:
        """Open/closed state of each contact of the last step (a copy)."""
        return np.array(self._closed, dtype=bool)

    @property
    def last_contact_forces(self) -> np.ndarray:
        """Each contact's force at the end of the last step (N, a copy); on a line with an
        overlap each head's, summed over its wires (:attr:`last_wire_forces` per wire)."""
        return np.array(self._Fout if self._cw is None else self._Fhead)

    def save(self) -> StepperState:
        """The state; with one contact (or none) ``in_contact``/``contact_force_N`` are
        scalars as they always were, with several they are arrays."""
        if self._nc > 1:
            closed, forces = np.array(self._closed), np.array(self._Fout)
        else:
            closed = bool(self._closed[0]) if self._nc == 1 else False
            forces = self.last_contact_force
        return StepperState(self.k, self.u.copy(), self._q.copy(), self._r.copy(),
                            self.slack.copy(), closed, forces,
                            None if self._cw is None else (tuple(self._ex_map),
                                                           self._n_heads))

    def restore(self, s: StepperState) -> None:
        self.k = s.k
        np.copyto(self.u, s.u)
        np.copyto(self._q, s.q)
        np.copyto(self._r, s.r)
        self.slack = s.slack.copy()
        closed = np.array(s.in_contact, dtype=bool, ndmin=1)
        forces = np.array(s.contact_force_N, dtype=float, ndmin=1)
        self._nc = -1
        self._set_contacts(len(closed))
        self._closed = [bool(c) for c in closed]
        self._Fout = [float(f) for f in forces] if len(forces) == len(closed) else \
            [0.0] * len(closed)
        self.last_contact_force = float(forces[0])
        if self._cw is not None and s.overlap_map is not None:
            self._ex_map, self._n_heads = list(s.overlap_map[0]), s.overlap_map[1]
            if len(self._ex_map) == len(self._Fout):
                self._fold_heads()
