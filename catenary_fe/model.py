"""Assembly of the planar FE catenary: two tensioned beams joined by tension-only droppers.

Coordinates: ``u`` holds vertical displacements (upward) and rotations from two straight
reference lines: the messenger at height ``E`` (the encumbrance) and the contact wire at
height 0, both at the support level. A dropper between messenger node m and contact node c
is stretched by ``s = (E + u_m) - u_c - l`` and carries ``k_d * s`` while ``s > 0``.

Everything here is assembled once; the matrices are scipy CSR (for products) and the
constant parts are plain arrays, so the solvers never rebuild them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .design import design_droppers, span_designs, stitched_line_lengths
from .elements import bending_stiffness, consistent_mass, tension_stiffness, uniform_load
from .errors import InputError
from .line import line_of, reference_heights
from .mesh import DOF_PER_NODE, W_C, W_M, Mesh, build_mesh
from .overlap import contact_rise
from .params import CatenaryParams

HALF_BANDWIDTH = 5  # element couples DOF 4j+o..4j+o+5; droppers 4j, 4j+2


@dataclass(frozen=True)
class CatenaryModel:
    """The assembled model. ``K`` includes supports and every dropper as active."""

    params: CatenaryParams
    mesh: Mesh
    K: sp.csr_matrix  # stiffness, all droppers active, supports included
    K_wires: sp.csr_matrix  # beams + supports only (no droppers): for stiffness damping
    M: sp.csr_matrix  # consistent mass of both wires plus lumped dropper masses
    mass_damping: np.ndarray  # Rayleigh alpha of each DOF: its wire's plus the global (1/s)
    stiffness_damping: np.ndarray  # Rayleigh beta on K_wires' rows: wire's plus global (s)
    f_gravity: np.ndarray  # gravity loads (N)
    dropper_m_dof: np.ndarray  # messenger DOF of each dropper
    dropper_c_dof: np.ndarray  # contact-wire DOF of each dropper
    dropper_length_m: np.ndarray  # unstretched length of each dropper
    dropper_stiffness_N_m: float
    dropper_damping_s: float = 0.0  # Rayleigh beta on each taut dropper's k_d (s)
    half_bandwidth: int = HALF_BANDWIDTH  # of K, K_wires and M (from the DOF map)
    # Height between the reference lines of each dropper's two wires (None: the encumbrance
    # E for all, the messenger or a stitch wire above a level contact wire): a compound
    # catenary's droppers hang from its auxiliary messenger, H above the contact wire; on a
    # line whose reference lines are not level (catenary.spans with height or encumbrance
    # changes, catenary_fe/line.py) the gap at each dropper. The contact wire's reference
    # height at each node (None: 0, level). ``u`` stays the displacement from the reference
    # lines.
    dropper_gap_m: np.ndarray | None = None
    contact_reference_m: np.ndarray | None = None
    # compound catenary: the hangers (bilateral springs, in K_wires), None otherwise
    hanger_m_dof: np.ndarray | None = None
    hanger_a_dof: np.ndarray | None = None
    hanger_length_m: np.ndarray | None = None
    # two tension sections with an overlap (catenary_fe/overlap.py): the contact wires the
    # pantograph meets, A's then B's, each (first_node, last_node, w DOF at each node, its
    # reference height above the running height at each node); None: the main contact wire
    contact_wires: tuple | None = None

    @property
    def n_dof(self) -> int:
        return self.mesh.n_dof

    @property
    def n_droppers(self) -> int:
        return len(self.dropper_m_dof)

    def dropper_stretch(self, u: np.ndarray) -> np.ndarray:
        """Stretch s of every dropper (m); tension = k_d*s where s > 0."""
        return (self.reference_gap + u[self.dropper_m_dof] - u[self.dropper_c_dof]
                - self.dropper_length_m)

    @property
    def reference_gap(self):
        """Height between the reference lines of each dropper's two wires (m): the
        encumbrance (a float) on a level simple or stitched line, else one value per
        dropper (a compound catenary's H, or the gap of a line with height changes)."""
        return self.params.encumbrance_m if self.dropper_gap_m is None else self.dropper_gap_m

    def dropper_force(self, u: np.ndarray) -> np.ndarray:
        """Tension of every dropper (N), zero when slack."""
        return self.dropper_stiffness_N_m * np.maximum(self.dropper_stretch(u), 0.0)

    @property
    def dropper_pretension_N(self) -> np.ndarray:
        """k_d*(E - l) of every dropper: the tension it would carry at zero displacement."""
        return self.dropper_stiffness_N_m * (self.reference_gap - self.dropper_length_m)

    def hanger_force(self, u: np.ndarray) -> np.ndarray:
        """Force of every hanger of a compound catenary (N, tension +; bilateral)."""
        aux = self.params.auxiliary
        s = (self.params.encumbrance_m - aux.height_m + u[self.hanger_m_dof]
             - u[self.hanger_a_dof] - self.hanger_length_m)
        return aux.hanger_stiffness_N_m * s

    def dropper_preload(self, active: np.ndarray | None = None) -> np.ndarray:
        """Load vector of the taut droppers (all by default) at zero displacement: the
        pretension pulls the messenger down and the contact wire up. A slack dropper's
        share goes together with its stiffness."""
        f = np.zeros(self.n_dof)
        pre = self.dropper_pretension_N
        if active is not None:
            pre = np.where(active, pre, 0.0)
        np.add.at(f, self.dropper_m_dof, -pre)
        np.add.at(f, self.dropper_c_dof, pre)
        return f

    def main_droppers(self) -> np.ndarray:
        """Which droppers hang the main contact wire (all but, with an overlap, those of the
        other section's wire inside it)."""
        if self.contact_wires is None:
            return np.ones(self.n_droppers, dtype=bool)
        return self.dropper_c_dof == self.mesh.dof(self.mesh.dropper_nodes, W_C)

    def support_contact_dofs(self) -> np.ndarray:
        """The vertical DOF of the contact wire in running at every support (the main
        contact wire's; with an overlap, the section's whose wire is in running there)."""
        sup = self.mesh.support_nodes
        if self.contact_wires is None:
            return self.mesh.dof(sup, W_C)
        lay = self.mesh.overlap
        out = np.empty(len(sup), dtype=np.int64)
        for i, node in enumerate(sup):
            lo, _, w, _ = self.contact_wires[lay.running_section(i)]
            out[i] = w[node - lo]
        return out

    def contact_wire_dofs(self) -> np.ndarray:
        return self.mesh.dof(np.arange(self.mesh.n_nodes), W_C)

    def messenger_dofs(self) -> np.ndarray:
        return self.mesh.dof(np.arange(self.mesh.n_nodes), W_M)


def _assemble_wire(n_el: int, offset: int, ke: np.ndarray, n_dof: int,
                   dof_per_node: int = DOF_PER_NODE) -> sp.coo_matrix:
    """Assemble identical 4x4 element matrices of one wire along the line."""
    return _assemble_on(np.arange(n_el + 1) * dof_per_node + offset, ke, n_dof)


def _assemble_on(w: np.ndarray, ke: np.ndarray, n_dof: int) -> sp.coo_matrix:
    """Identical 4x4 element matrices of one wire whose node i has DOFs ``w[i], w[i] + 1``
    (``[w, theta]``), its elements joining consecutive nodes."""
    w = np.asarray(w)
    n_el = len(w) - 1
    dofs = np.stack([w[:-1], w[:-1] + 1, w[1:], w[1:] + 1], axis=1)
    rows = np.repeat(dofs, 4, axis=1).ravel()
    cols = np.tile(dofs, (1, 4)).ravel()
    vals = np.tile(ke.ravel(), n_el)
    return sp.coo_matrix((vals, (rows, cols)), shape=(n_dof, n_dof))


def assemble_tensioned_beam(n_el: int, L: float, EI: float, T: float, rho: float,
                            offset: int = 0, dof_per_node: int = 2
                            ) -> tuple[sp.csr_matrix, sp.csr_matrix, np.ndarray]:
    """Stiffness, consistent mass and unit-gravity load (per m/s^2) of one tensioned beam of
    ``n_el`` elements, its DOFs ``[w, theta]`` at ``node*dof_per_node + offset``.

    The catenary uses this for each wire (``dof_per_node=4``); closed-form tests use it
    alone (``dof_per_node=2``)."""
    n_dof = (n_el + 1) * dof_per_node
    return assemble_wire_on(np.arange(n_el + 1) * dof_per_node + offset, L, EI, T, rho, n_dof)


def assemble_wire_on(w: np.ndarray, L: float, EI: float, T: float, rho: float, n_dof: int
                     ) -> tuple[sp.csr_matrix, sp.csr_matrix, np.ndarray]:
    """:func:`assemble_tensioned_beam` of a wire whose node i has the DOFs ``w[i]``,
    ``w[i] + 1`` of an ``n_dof`` system (any DOF map, catenary_fe/dofmap.py)."""
    w = np.asarray(w)
    ke = bending_stiffness(EI, L) + tension_stiffness(T, L)
    K = _assemble_on(w, ke, n_dof).tocsr()
    M = _assemble_on(w, consistent_mass(rho, L), n_dof).tocsr()
    fe = uniform_load(-rho, L)
    f = np.zeros(n_dof)
    for k, (node_shift, dof) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
        np.add.at(f, w[node_shift:len(w) - 1 + node_shift] + dof, fe[k])
    return K, M, f


def dropper_stiffness(dm: np.ndarray, dc: np.ndarray, kd: float, n_dof: int) -> sp.coo_matrix:
    """Stiffness k_d g g^T (g = e_m - e_c) of the droppers joining DOFs ``dm`` and ``dc``."""
    rows = np.concatenate([dm, dc, dm, dc])
    cols = np.concatenate([dm, dc, dc, dm])
    k = np.full(len(dm), float(kd))
    return sp.coo_matrix((np.concatenate([k, k, -k, -k]), (rows, cols)), shape=(n_dof, n_dof))


def _add_dropper_masses(cat: CatenaryParams, n: int, dm: np.ndarray, dc: np.ndarray,
                        M_parts: list, f: np.ndarray) -> None:
    """The droppers' masses and weights (droppers joining DOFs ``dm`` above, ``dc`` below)
    appended to ``M_parts`` and added to ``f``: a dropper's weight half on each wire's node
    (the upper wire carries it all through the dropper either way), with the same split as
    lumped mass; each clamp its own mass and weight on its own wire's node."""
    g = cat.gravity_m_s2
    m_d = cat.dropper_weight_N / g
    M_parts.append(_diag(n, dm, m_d / 2))
    M_parts.append(_diag(n, dc, m_d / 2))
    np.add.at(f, dm, -cat.dropper_weight_N / 2)
    np.add.at(f, dc, -cat.dropper_weight_N / 2)
    for dofs, m_clamp in ((dm, cat.dropper_clamp_mass_messenger_kg),
                          (dc, cat.dropper_clamp_mass_contact_kg)):
        if m_clamp > 0:
            M_parts.append(_diag(n, dofs, m_clamp))
            np.add.at(f, dofs, -m_clamp * g)


def _diag(n_dof: int, dofs: np.ndarray, values) -> sp.coo_matrix:
    dofs = np.asarray(dofs)
    vals = np.broadcast_to(np.asarray(values, dtype=float), dofs.shape)
    return sp.coo_matrix((vals, (dofs, dofs)), shape=(n_dof, n_dof))


def build_model(cat: CatenaryParams, dropper_lengths_m: np.ndarray | None = None
                ) -> CatenaryModel:
    """Assemble the catenary. Dropper lengths default to the design formulas (one span's
    lengths repeated in every span; on a line given span by span, each span's own design).
    Given, ``dropper_lengths_m`` is one span's lengths (repeated) or every dropper's."""
    mesh = build_mesh(cat)
    if mesh.overlap is not None:
        return _build_overlap_model(cat, mesh, dropper_lengths_m)
    n = mesh.n_dof
    L = mesh.element_length_m
    g = cat.gravity_m_s2
    gap = ref = None
    if cat.spans:
        lengths, gap, ref = _line_references(cat, mesh, dropper_lengths_m)
    else:
        if dropper_lengths_m is None:
            dropper_lengths_m = design_droppers(cat).length_m
        lengths = line_dropper_lengths(cat, dropper_lengths_m)

    K_parts, M_parts, f = [], [], np.zeros(n)
    alpha, beta = np.zeros(n), np.zeros(n)
    all_nodes = np.arange(mesh.n_nodes)
    wires = [(cat.messenger, mesh.dof(all_nodes, W_M)), (cat.contact_wire,
                                                         mesh.dof(all_nodes, W_C))]
    if mesh.has_extra_wires:  # stitch wires (stitch.py) or the auxiliary (compound.py)
        extra_params = cat.stitch if cat.stitch is not None else cat.auxiliary
        wires += [(extra_params, mesh.dofmap.extra_w_dofs(k))
                  for k in range(len(mesh.dofmap.extra))]
    for wire, wire_dofs in wires:
        Kw, Mw, fw = assemble_wire_on(wire_dofs, L, wire.bending_stiffness, wire.tension_N,
                                      wire.mass_per_length_kg_m, n)
        K_parts.append(Kw)
        M_parts.append(Mw)
        f += g * fw
        for d in (wire_dofs, wire_dofs + 1):
            # per-wire and global Rayleigh factors add: C = sum_w (a_w M_w + b_w K_w)
            # + a_g M + b_g K (M and K_wires are block-diagonal by wire, so a row scaling
            # by a per-wire constant keeps C symmetric)
            alpha[d] = wire.damping_mass_1_s + cat.damping_mass_1_s
            beta[d] = wire.damping_stiffness_s + cat.damping_stiffness_s

    sup = mesh.support_nodes
    ends = np.array([0, mesh.n_nodes - 1])
    K_parts.append(_diag(n, mesh.dof(sup, W_M), cat.messenger_support_stiffness_N_m))
    K_parts.append(_diag(n, mesh.dof(sup, W_C), cat.registration_arm_stiffness_N_m))
    K_parts.append(_diag(n, mesh.dof(ends, W_M), cat.end_anchor_stiffness_N_m))
    K_parts.append(_diag(n, mesh.dof(ends, W_C), cat.end_anchor_stiffness_N_m))
    links = stitch_clamps(mesh) if cat.stitch is not None else None
    if links is not None:  # stiff vertical links joining each stitch wire end to the messenger
        K_parts.append(dropper_stiffness(links[0], links[1], cat.stitch.clamp_stiffness_N_m, n))
    hangers = None
    if cat.auxiliary is not None:  # compound: supports, and hangers to the messenger
        aux = cat.auxiliary
        a_sup = mesh.dofmap.extra_dof(0, sup)
        K_parts.append(_diag(n, a_sup, aux.support_stiffness_N_m))
        hangers = (mesh.dof(mesh.hanger_nodes, W_M), mesh.dofmap.extra_dof(0, mesh.hanger_nodes))
        K_parts.append(dropper_stiffness(hangers[0], hangers[1], aux.hanger_stiffness_N_m, n))
        hanger_lengths = np.tile(compound_hanger_lengths(cat), cat.n_spans)
        pre = aux.hanger_stiffness_N_m * (cat.encumbrance_m - aux.height_m - hanger_lengths)
        np.add.at(f, hangers[0], -pre - aux.hanger_weight_N / 2)
        np.add.at(f, hangers[1], pre - aux.hanger_weight_N / 2)
        for d in hangers:
            M_parts.append(_diag(n, d, aux.hanger_weight_N / g / 2))
    K_wires = sum(K_parts[1:], K_parts[0]).tocsr()

    dm = mesh.dof(mesh.dropper_nodes, W_M)
    if mesh.has_extra_wires:  # droppers within a stitch wire hang from it
        on = np.flatnonzero(mesh.dropper_wire >= 0)
        for i in on:
            dm[i] = mesh.dofmap.extra_dof(int(mesh.dropper_wire[i]), mesh.dropper_nodes[i])
    dc = mesh.dof(mesh.dropper_nodes, W_C)
    kd = cat.dropper_stiffness_N_m
    K = (K_wires + dropper_stiffness(dm, dc, kd, n)).tocsr()

    _add_dropper_masses(cat, n, dm, dc, M_parts, f)
    # Registration arms: mass on the contact wire's vertical DOF at each support, no weight
    # (the hinge carries it). Like the dropper masses it takes that DOF's alpha damping,
    # since the damping is formed from M.
    M_parts.append(_diag(n, mesh.dof(sup, W_C), cat.registration_arm_mass_kg))
    M = sum(M_parts[1:], M_parts[0]).tocsr()
    for A in (K, K_wires, M):
        A.sum_duplicates()
        A.eliminate_zeros()
    return CatenaryModel(params=cat, mesh=mesh, K=K, K_wires=K_wires, M=M,
                         mass_damping=alpha, stiffness_damping=beta, f_gravity=f,
                         dropper_m_dof=dm, dropper_c_dof=dc, dropper_length_m=lengths,
                         dropper_stiffness_N_m=kd,
                         dropper_damping_s=(cat.damping_stiffness_s
                                            if cat.damping_stiffness_droppers else 0.0),
                         half_bandwidth=_bandwidth(mesh, dm, dc, links if hangers is None
                                                   else hangers),
                         dropper_gap_m=(gap if cat.auxiliary is None else
                                        np.full(len(dm), cat.auxiliary.height_m)),
                         contact_reference_m=ref,
                         hanger_m_dof=None if hangers is None else hangers[0],
                         hanger_a_dof=None if hangers is None else hangers[1],
                         hanger_length_m=None if hangers is None else hanger_lengths)


def _build_overlap_model(cat: CatenaryParams, mesh: Mesh, dropper_lengths_m
                         ) -> CatenaryModel:
    """:func:`build_model` of two tension sections with an overlap (catenary_fe/overlap.py):
    each section's messenger and contact wire one tensioned beam along its own nodes, its
    own supports, registration arms and end anchors, its droppers from the design (one
    span's lengths, or ``dropper_lengths_m``: one span's, repeated), shortened by the rise
    of its contact wire at the dropper."""
    n = mesh.n_dof
    L = mesh.element_length_m
    g = cat.gravity_m_s2
    lay = mesh.overlap
    mA, cA, mB, cB = mesh.wires
    K_parts, M_parts, f = [], [], np.zeros(n)
    alpha, beta = np.zeros(n), np.zeros(n)
    for wire, params in ((mA, cat.messenger), (cA, cat.contact_wire), (mB, cat.messenger),
                         (cB, cat.contact_wire)):
        Kw, Mw, fw = assemble_wire_on(wire.w, L, params.bending_stiffness, params.tension_N,
                                      params.mass_per_length_kg_m, n)
        K_parts.append(Kw)
        M_parts.append(Mw)
        f += g * fw
        for d in (wire.w, wire.w + 1):
            alpha[d] = params.damping_mass_1_s + cat.damping_mass_1_s
            beta[d] = params.damping_stiffness_s + cat.damping_stiffness_s
    for sec, (mw, cw) in enumerate(((mA, cA), (mB, cB))):
        sup = mesh.support_nodes[lay.section_supports(sec, cat.n_spans)]
        ends = np.array([mw.first_node, mw.last_node])
        K_parts.append(_diag(n, mw.dof(sup), cat.messenger_support_stiffness_N_m))
        K_parts.append(_diag(n, cw.dof(sup), cat.registration_arm_stiffness_N_m))
        K_parts.append(_diag(n, mw.dof(ends), cat.end_anchor_stiffness_N_m))
        K_parts.append(_diag(n, cw.dof(ends), cat.end_anchor_stiffness_N_m))
        M_parts.append(_diag(n, cw.dof(sup), cat.registration_arm_mass_kg))
    K_wires = sum(K_parts[1:], K_parts[0]).tocsr()

    sec = mesh.dropper_section
    nodes = mesh.dropper_nodes
    dm = np.where(sec == 0, mA.w[np.clip(nodes - mA.first_node, 0, len(mA.w) - 1)],
                  mB.w[np.clip(nodes - mB.first_node, 0, len(mB.w) - 1)])
    dc = np.where(sec == 0, cA.w[np.clip(nodes - cA.first_node, 0, len(cA.w) - 1)],
                  cB.w[np.clip(nodes - cB.first_node, 0, len(cB.w) - 1)])
    one_span = (design_droppers(cat).length_m if dropper_lengths_m is None
                else np.asarray(dropper_lengths_m, dtype=float))
    if len(one_span) != cat.n_droppers:
        raise InputError(f"dropper lengths: {len(one_span)} given for {cat.n_droppers} "
                         "droppers a span (a line with an overlap takes one span's lengths)")
    xd = nodes * L
    rise = np.where(sec == 0, contact_rise(cat, lay, cA, xd), contact_rise(cat, lay, cB, xd))
    lengths = one_span[mesh.dropper_in_span] - rise
    gap = cat.encumbrance_m - rise
    if np.any(lengths <= 0):
        raise InputError("catenary.overlap.rise_m: a raised contact wire leaves no dropper "
                         f"length (shortest {float(np.min(lengths)):.3f} m); lower the rise")
    kd = cat.dropper_stiffness_N_m
    K = (K_wires + dropper_stiffness(dm, dc, kd, n)).tocsr()
    _add_dropper_masses(cat, n, dm, dc, M_parts, f)
    M = sum(M_parts[1:], M_parts[0]).tocsr()
    for A in (K, K_wires, M):
        A.sum_duplicates()
        A.eliminate_zeros()
    coo = K.tocoo()
    band = int(np.max(np.abs(coo.row - coo.col)))
    contacts = tuple((w.first_node, w.last_node, w.w.copy(),
                      contact_rise(cat, lay, w, np.arange(w.first_node, w.last_node + 1) * L))
                     for w in (cA, cB))
    return CatenaryModel(params=cat, mesh=mesh, K=K, K_wires=K_wires, M=M,
                         mass_damping=alpha, stiffness_damping=beta, f_gravity=f,
                         dropper_m_dof=dm, dropper_c_dof=dc, dropper_length_m=lengths,
                         dropper_stiffness_N_m=kd,
                         dropper_damping_s=(cat.damping_stiffness_s
                                            if cat.damping_stiffness_droppers else 0.0),
                         half_bandwidth=band, dropper_gap_m=gap, contact_reference_m=None,
                         contact_wires=contacts)


def compound_hanger_lengths(cat: CatenaryParams) -> np.ndarray:
    """One span's hanger lengths: the design's (catenary_fe/design.py), shortened by their
    static stretch G/k_h unless ``dropper_length_correction = "none"``."""
    d = design_droppers(cat)
    if cat.dropper_length_correction == "none":
        return d.hanger_length_m
    return d.hanger_length_m - d.hanger_load_N / cat.auxiliary.hanger_stiffness_N_m


def _bandwidth(mesh: Mesh, dm: np.ndarray, dc: np.ndarray, links) -> int:
    """Half-bandwidth of the model's matrices: 5 on the two main wires alone, wider where
    extra wires add DOFs (catenary_fe/dofmap.py)."""
    if not mesh.has_extra_wires:
        return HALF_BANDWIDTH
    a, b = [dm], [dc]
    if links is not None:
        a.append(links[0])
        b.append(links[1])
    return mesh.dofmap.half_bandwidth((np.concatenate(a), np.concatenate(b)))


def stitch_clamps(mesh: Mesh) -> tuple[np.ndarray, np.ndarray] | None:
    """(stitch-wire DOFs, messenger DOFs) of the clamps at both ends of every stitch wire,
    or None without stitch wires."""
    if not mesh.has_extra_wires:
        return None
    dm_ = mesh.dofmap
    s, m = [], []
    for k, w in enumerate(dm_.extra):
        for node in (w.first_node, w.last_node):
            s.append(int(dm_.extra_dof(k, node)))
            m.append(int(mesh.dof(node, W_M)))
    return np.array(s, dtype=np.int64), np.array(m, dtype=np.int64)


def line_dropper_lengths(cat: CatenaryParams, lengths_m) -> np.ndarray:
    """Unstretched length of every dropper of the line from one span's lengths (repeated in
    every span) or the line's (n_spans times as many). With stitch wires, the droppers of
    the two end spans within the stitch length of the line's ends hang from the messenger
    (there is no stitch wire at an anchor), and the end spans' messenger and first stitch
    wires carry other loads: every dropper takes the line design's length
    (:func:`catenary_fe.design.stitched_line_lengths`) plus the correction the span's
    lengths carry against the inner span's design."""
    lengths_m = np.asarray(lengths_m, dtype=float)
    nd = cat.n_droppers
    if len(lengths_m) == nd * cat.n_spans:
        return lengths_m.copy()
    if len(lengths_m) != nd:
        raise ValueError(f"{len(lengths_m)} dropper lengths for {nd} droppers a span")
    out = np.tile(lengths_m, cat.n_spans)
    if cat.stitch is not None:  # the end spans' design differs from the inner spans'
        out += stitched_line_lengths(cat) - np.tile(design_droppers(cat).length_m, cat.n_spans)
    return out


def _line_references(cat: CatenaryParams, mesh: Mesh, dropper_lengths_m
                     ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Dropper lengths, reference gaps and contact-wire reference heights of a line given
    span by span (``catenary.spans``): each span's lengths from its own design unless given
    (every dropper's, or one span's repeated where every span has that many droppers); the
    gaps and heights None where the reference lines are level (today's arithmetic)."""
    n_d = len(mesh.dropper_nodes)
    if dropper_lengths_m is None:
        lengths = np.concatenate([d.length_m for d in span_designs(cat)])
    else:
        given = np.asarray(dropper_lengths_m, dtype=float)
        if len(given) == n_d:
            lengths = given.copy()
        elif n_d == len(given) * mesh.n_spans and \
                np.all(np.bincount(mesh.dropper_span) == len(given)):
            lengths = np.tile(given, mesh.n_spans)
            if cat.stitch is not None:  # each span's design against the inner span's
                lengths += (np.concatenate([d.length_m for d in span_designs(cat)])
                            - np.tile(design_droppers(cat).length_m, mesh.n_spans))
        else:
            raise InputError(f"dropper lengths: {len(given)} given, the line has {n_d} "
                             f"droppers in {mesh.n_spans} spans of different layouts")
    line = line_of(cat)
    if line.level and line.encumbrance_m[0] == cat.encumbrance_m:
        return lengths, None, None
    zc, _ = reference_heights(cat, mesh.x_m)
    xd = mesh.dropper_nodes * mesh.element_length_m
    return lengths, np.interp(xd, line.support_x_m, line.encumbrance_m), zc


def to_banded_upper(A: sp.spmatrix, u: int = HALF_BANDWIDTH) -> np.ndarray:
    """Upper banded storage for LAPACK ``pbtrf`` (``scipy.linalg.cholesky_banded``)."""
    A = sp.csr_matrix(A)
    n = A.shape[0]
    ab = np.zeros((u + 1, n))
    for d in range(u + 1):
        ab[u - d, d:] = A.diagonal(d)
    # Guard: nothing may lie outside the band (the DOF numbering promises it).
    coo = A.tocoo()
    if coo.nnz and np.max(np.abs(coo.col - coo.row)) > u:
        raise ValueError("matrix bandwidth exceeds the banded storage")
    return ab
