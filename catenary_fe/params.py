"""Parameters of the catenary, as frozen dataclasses with units in their names.

Each field carries metadata used by the scenario loader and the scenario reference
(``docs/scenario.md`` is generated from these): ``unit``, ``doc`` and ``check``
(``"positive"``, ``"nonnegative"`` or ``None``). A field without a default is required; a
field with ``required=True`` has a default for code that builds the dataclass directly, but a
scenario file must still give it (or inherit it through ``extends``): it describes the line
and has no physical default. ``required="unless:KEY"`` makes it required unless KEY is given.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, field

G_STANDARD = 9.81  # m/s^2, the paper's value


def field_spec(default=MISSING, *, unit: str = "", doc: str = "", check: str | None = None,
               default_factory=MISSING, required: bool | str = False):
    """A dataclass field with the metadata the scenario loader reads; no default = required
    (``required`` as in the module docstring)."""
    return field(default=default, default_factory=default_factory,
                 metadata={"unit": unit, "doc": doc, "check": check, "required": required})


@dataclass(frozen=True)
class WireParams:
    """One tensioned wire (messenger or contact wire), modelled as a tensioned beam."""

    tension_N: float = field_spec(unit="N", doc="Axial tension (initial axial force of the beam).",
                                  check="positive")
    mass_per_length_kg_m: float = field_spec(unit="kg/m", doc="Mass per unit length.",
                                             check="positive")
    area_mm2: float = field_spec(0.0, unit="mm^2", doc="Cross-section area; sets EI = E*A^2/(4*pi) "
                                 "for a round solid section unless bending_stiffness_N_m2 is given "
                                 "(then not needed).", check="nonnegative",
                                 required="unless:bending_stiffness_N_m2")
    youngs_modulus_GPa: float = field_spec(0.0, unit="GPa", doc="Young's modulus (with area_mm2, "
                                           "for EI; not needed when bending_stiffness_N_m2 is "
                                           "given).", check="nonnegative",
                                           required="unless:bending_stiffness_N_m2")
    bending_stiffness_N_m2: float = field_spec(0.0, unit="N*m^2", doc="Bending stiffness EI; 0 "
                                               "means from area_mm2 and youngs_modulus_GPa. Given, "
                                               "it wins over them.", check="nonnegative")
    damping_mass_1_s: float = field_spec(0.0, unit="1/s", doc="Rayleigh mass-proportional damping "
                                         "factor alpha (C = alpha*M + beta*K). The paper's "
                                         "'damping' column is read as this.", check="nonnegative")
    damping_stiffness_s: float = field_spec(0.0, unit="s", doc="Rayleigh stiffness-proportional "
                                            "damping factor beta.", check="nonnegative")

    @property
    def bending_stiffness(self) -> float:
        """EI in N*m^2 (round solid section I = A^2/(4*pi) unless overridden)."""
        if self.bending_stiffness_N_m2 > 0:
            return self.bending_stiffness_N_m2
        area_m2 = self.area_mm2 * 1e-6
        return self.youngs_modulus_GPa * 1e9 * area_m2**2 / (4 * math.pi)


@dataclass(frozen=True)
class StitchParams(WireParams):
    """Stitch wires (Y-wires), one centred on every support but the line's two ends.

    Each is a tensioned wire of ``length_m`` clamped to the messenger at its two ends,
    carrying the droppers that lie within its length (catenary_fe/stitch.py)."""

    length_m: float = field_spec(0.0, unit="m", doc="Length of the stitch wire, centred on "
                                 "the support; half of it must be a whole number of elements "
                                 "and less than half the span. Every dropper within it hangs "
                                 "from it.", check="positive", required=True)
    clamp_stiffness_N_m: float = field_spec(1.0e7, unit="N/m", doc="Vertical stiffness of each "
                                            "of the two clamps joining the stitch wire's ends "
                                            "to the messenger (a stiff link: the ends follow "
                                            "the messenger to F/k, about 1e-5 m).",
                                            check="positive")


@dataclass(frozen=True)
class AuxiliaryParams(WireParams):
    """Auxiliary messenger of a compound catenary, along the whole line.

    It runs between the messenger and the contact wire, held at every support and hung
    from the messenger by hangers; every dropper of ``catenary.dropper_x_m`` hangs from it
    (catenary_fe/compound.py)."""

    height_m: float = field_spec(0.0, unit="m", doc="Height of the auxiliary messenger above "
                                 "the contact wire at the supports (less than the "
                                 "encumbrance).", check="positive", required=True)
    hanger_x_m: tuple[float, ...] = field_spec((), unit="m", doc="Positions of the hangers "
                                               "joining it to the messenger, from the span's "
                                               "first support, strictly increasing, inside "
                                               "(0, span_m), each on a node.", required=True)
    hanger_stiffness_N_m: float = field_spec(50_000.0, unit="N/m", doc="Axial stiffness of a "
                                             "hanger (bilateral: a hanger never slackens in "
                                             "this model).", check="positive")
    hanger_weight_N: float = field_spec(0.0, unit="N", doc="Weight of one hanger, half on "
                                        "each wire (load and mass).", check="nonnegative")
    support_stiffness_N_m: float = field_spec(1.0e7, unit="N/m", doc="Vertical spring holding "
                                              "it at each support (and at the line's ends).",
                                              check="positive")


@dataclass(frozen=True)
class SpanRange:
    """One span, or ``count`` equal spans in a row, of a line given span by span: an entry of
    ``[[catenary.spans]]``, the entries in order along the line from its first support. A key
    left out takes the ``[catenary]`` value of the same name; the values at a support
    (``contact_height_m``, ``encumbrance_m``, ``stagger_m``) are those at the first support of
    every span of the entry, and the line's last support takes those of the last span (the
    line ends as its last span begins). The contact wire and the messenger run straight
    between two supports (plus the design sag and presag)."""

    count: int = field_spec(1, unit="-", doc="Number of equal spans in a row this entry "
                            "describes.", check="positive")
    length_m: float | None = field_spec(None, unit="m", doc="Span length; not set: "
                                        "catenary.span_m.", check="positive")
    dropper_x_m: tuple[float, ...] | None = field_spec(None, unit="m", doc="Dropper positions "
                                                       "from the span's first support, strictly "
                                                       "increasing, inside (0, length_m); not "
                                                       "set: catenary.dropper_x_m.")
    encumbrance_m: float | None = field_spec(None, unit="m", doc="Messenger-to-contact-wire "
                                             "height at the span's first support; not set: "
                                             "catenary.encumbrance_m.", check="positive")
    stagger_m: float | None = field_spec(None, unit="m", doc="Lateral offset of the contact "
                                         "wire at the span's first support (its side: "
                                         "stagger_side); not set: catenary.stagger_m.",
                                         check="nonnegative")
    stagger_side: str = field_spec("alternate", unit="-", doc="Which side the wire is "
                                   "registered on at the first support of each span of the "
                                   "entry: 'alternate' (the zig-zag: left at even supports, "
                                   "right at odd ones, counted from the line's first), 'left' "
                                   "or 'right' of the running direction at every one (a "
                                   "curve's stagger all to the outside: 'left' in a curve to "
                                   "the right).", check="choice:alternate,left,right")
    presag_design_m: float | None = field_spec(None, unit="m", doc="Design presag of the "
                                               "span's contact wire (as catenary."
                                               "presag_design_m, e.g. length_m/2000); not "
                                               "set: catenary.presag_design_m.",
                                               check="nonnegative")
    contact_height_m: float = field_spec(0.0, unit="m", doc="Contact wire height at the span's "
                                         "first support relative to the line's nominal height "
                                         "(negative: lower, e.g. under a bridge); the messenger "
                                         "support follows at the encumbrance above it.")


@dataclass(frozen=True)
class OverlapParams:
    """Two tension sections with an overlap (uninsulated, mechanical; docs/overlap.md).

    Section A runs from the line's first support to the overlap's last support, section B
    from the overlap's first support to the line's last; in the overlap's spans both have
    their own messenger, contact wire, droppers, supports and registration arms, each
    ending at its own anchor (catenary_fe/overlap.py)."""

    first_span: int = field_spec(0, unit="-", doc="1-based index of the overlap's first span "
                                 "in the line of catenary.n_spans equal spans (section A: "
                                 "spans 1 to first_span + n_spans - 1; section B: spans "
                                 "first_span to the last).", check="positive", required=True)
    n_spans: int = field_spec(3, unit="-", doc="Number of spans of the overlap (both contact "
                              "wires present).", check="positive")
    rise_m: tuple[float, ...] = field_spec((), unit="m", doc="Height above the running height "
                                           "of section A's contact wire (the one leaving) at "
                                           "each of the overlap's n_spans + 1 supports, first "
                                           "0, non-decreasing; section B's (the one coming in) "
                                           "are the same in reverse order. Empty: 0 at every "
                                           "support but the last, 0.5 m there (both wires at "
                                           "running height in the inner spans, each rising "
                                           "0.5 m over the outer span to its anchor).")
    pickup_height_m: float | None = field_spec(None, unit="m", doc="The hard-spot check: a "
                                               "contact wire may be met only where its design "
                                               "height above the running height is at most "
                                               "this (section B's from where it comes down to "
                                               "it, section A's up to where it rises above "
                                               "it); a run reports each wire's pass or fail "
                                               "with where it was met. Not set: 0.12 m, the "
                                               "UIC 799 OR uplift limit at a support that the "
                                               "run checks (docs/overlap.md).",
                                               check="positive")


@dataclass(frozen=True)
class CatenaryParams:
    """Identical spans: simple (docs/references/paper.md, sections 2-3), stitched, compound."""

    span_m: float = field_spec(unit="m", doc="Span length between two supports.", check="positive")
    dropper_x_m: tuple[float, ...] = field_spec(unit="m", doc="Dropper positions from the span's "
                                                "first support, strictly increasing, inside (0, "
                                                "span_m).")
    encumbrance_m: float = field_spec(unit="m", doc="Messenger-to-contact-wire height at the "
                                      "support.", check="positive")
    messenger: WireParams = field_spec(doc="Messenger wire.")
    contact_wire: WireParams = field_spec(doc="Contact wire.")
    n_spans: int = field_spec(10, unit="-", doc="Number of spans in the FE model (with "
                              "catenary.spans: their total count, which it must equal if "
                              "given).", check="positive", required="unless:spans")
    presag_design_m: float = field_spec(0.0, unit="m", doc="Design presag of the contact wire at "
                                        "mid-span, between the first and last droppers (S/2000 = "
                                        "0.025 m in the paper). 0 = level contact wire.",
                                        check="nonnegative", required=True)
    dropper_weight_N: float = field_spec(0.0, unit="N", doc="Weight of one dropper (the paper's "
                                         "w_d); added to each dropper's load and, as mass, half to "
                                         "each wire.", check="nonnegative", required=True)
    dropper_clamp_mass_messenger_kg: float = field_spec(0.0, unit="kg", doc="Mass of each "
                                                        "dropper's clamp on the messenger, "
                                                        "lumped on its messenger node with its "
                                                        "weight (the messenger carries it; on top "
                                                        "of dropper_weight_N).",
                                                        check="nonnegative")
    dropper_clamp_mass_contact_kg: float = field_spec(0.0, unit="kg", doc="Mass of each dropper's "
                                                      "clamp on the contact wire, lumped on its "
                                                      "contact-wire node with its weight (the "
                                                      "dropper carries it: it adds to the "
                                                      "dropper's design load).",
                                                      check="nonnegative")
    dropper_stiffness_N_m: float = field_spec(50_000.0, unit="N/m", doc="Axial stiffness of a "
                                              "dropper (tension only).", check="positive",
                                              required=True)
    messenger_support_stiffness_N_m: float = field_spec(1.0e7, unit="N/m", doc="Vertical ground "
                                                        "spring holding the messenger at each "
                                                        "support (the paper gives no value; "
                                                        "stiff).", check="positive", required=True)
    registration_arm_stiffness_N_m: float = field_spec(213.0, unit="N/m", doc="Vertical ground "
                                                       "spring of the registration arm holding the "
                                                       "contact wire at each support.",
                                                       check="nonnegative", required=True)
    registration_arm_mass_kg: float = field_spec(0.0, unit="kg", doc="Mass of the registration arm "
                                                 "moving with the contact wire at each support, "
                                                 "lumped on the wire's node (dynamic only: the "
                                                 "arm's weight is carried by its hinge; it shares "
                                                 "the contact wire's mass-proportional damping). "
                                                 "The paper gives none: 0.", check="nonnegative")
    end_anchor_stiffness_N_m: float = field_spec(1.0e7, unit="N/m", doc="Vertical spring holding "
                                                 "both wires at the two ends of the line "
                                                 "(anchoring).", check="nonnegative")
    stagger_m: float = field_spec(0.2, unit="m", doc="Lateral offset of the contact wire at the "
                                  "registration arms, alternating +/- from support to support.",
                                  check="nonnegative", required=True)
    element_length_m: float = field_spec(0.05, unit="m", doc="Beam element length; must divide the "
                                         "span and put a node at every dropper.", check="positive")
    gravity_m_s2: float = field_spec(G_STANDARD, unit="m/s^2", doc="Gravitational acceleration.",
                                     check="positive")
    damping_mass_1_s: float = field_spec(0.0, unit="1/s", doc="Global Rayleigh mass-proportional "
                                         "factor alpha: adds alpha*M of the whole assembled system "
                                         "(both wires, dropper and arm masses) to the damping, on "
                                         "top of the per-wire values (the two add up).",
                                         check="nonnegative")
    damping_stiffness_s: float = field_spec(0.0, unit="s", doc="Global Rayleigh "
                                            "stiffness-proportional factor beta: adds beta*K of "
                                            "the assembled catenary: both wires' beams, the "
                                            "messenger supports, the registration arms, the end "
                                            "anchors and (see damping_stiffness_droppers) the taut "
                                            "droppers; never the pantograph contact. Adds to the "
                                            "per-wire values.", check="nonnegative")
    damping_stiffness_droppers: bool = field_spec(True, unit="-", doc="Whether the global beta "
                                                  "also acts on the droppers (beta*k_d while a "
                                                  "dropper is taut, none while slack, like its "
                                                  "stiffness). The per-wire beta never does.")
    stitch: StitchParams | None = field_spec(None, doc="Stitch wires at the supports (a "
                                             "[catenary.stitch] table); none by default: a "
                                             "simple catenary.")
    auxiliary: AuxiliaryParams | None = field_spec(None, doc="Auxiliary messenger of a "
                                                   "compound catenary (a "
                                                   "[catenary.auxiliary] table); none by "
                                                   "default.")
    overlap: OverlapParams | None = field_spec(None, doc="Two tension sections with an "
                                               "overlap (a [catenary.overlap] table); none "
                                               "by default: one tension section.")
    spans: tuple[SpanRange, ...] = field_spec((), unit="-", doc="The line span by span (see "
                                              "[[catenary.spans]]); not given: n_spans equal "
                                              "spans of span_m.")
    gradient_max: float = field_spec(1.0 / 1000, unit="-", doc="Largest contact wire gradient "
                                     "(height change over span length) allowed in a span. "
                                     "Default 1/1000: the limit commonly quoted from EN 50119 "
                                     "for v >= 250 km/h, not sourced from the standard's text "
                                     "here (docs/line.md); set it for the line's speed.",
                                     check="positive")
    gradient_change_max: float = field_spec(1.0 / 2000, unit="-", doc="Largest change of the "
                                            "contact wire gradient from one span to the next. "
                                            "Default 1/2000 (as gradient_max: quoted, not "
                                            "sourced; docs/line.md).", check="positive")
    dropper_length_correction: str = field_spec("none", unit="-", doc="'none': lengths from the "
                                                "design formulas (the paper); 'stretch': shortened "
                                                "by the static stretch F_i/k_d; 'iterate': "
                                                "corrected against the FE static solution until "
                                                "the presag meets the design.",
                                                check="choice:none,stretch,iterate")

    def __post_init__(self):
        if self.spans:  # the list decides the number of spans (checked against a given one)
            object.__setattr__(self, "n_spans", sum(r.count for r in self.spans))

    @property
    def n_droppers(self) -> int:
        """Droppers per span (of the nominal span; see ``uniform``)."""
        return len(self.dropper_x_m)

    @property
    def uniform(self) -> bool:
        """Whether the line is today's: ``n_spans`` equal spans of ``span_m``, every support at
        the nominal height and encumbrance (a ``spans`` list may still describe it)."""
        if not self.spans:
            return True
        return all((r.length_m is None or r.length_m == self.span_m)
                   and (r.dropper_x_m is None or tuple(r.dropper_x_m) == tuple(self.dropper_x_m))
                   and (r.encumbrance_m is None or r.encumbrance_m == self.encumbrance_m)
                   and (r.stagger_m is None or r.stagger_m == self.stagger_m)
                   and r.stagger_side == "alternate"
                   and (r.presag_design_m is None
                        or r.presag_design_m == self.presag_design_m)
                   and r.contact_height_m == 0.0 for r in self.spans)

    @property
    def length_m(self) -> float:
        if not self.spans:
            return self.span_m * self.n_spans
        return float(sum(r.count * (self.span_m if r.length_m is None else r.length_m)
                         for r in self.spans))


@dataclass(frozen=True)
class ContactParams:
    """Penalty contact between the pan head and the contact wire."""

    stiffness_N_m: float = field_spec(50_000.0, unit="N/m", doc="Penalty contact stiffness.",
                                      check="positive")
    damping_N_s_m: float = field_spec(0.0, unit="N*s/m", doc="Penalty contact damping (acts only "
                                      "while in contact).", check="nonnegative")
    collector_half_width_m: float = field_spec(0.6, unit="m", doc="Half-length of the collector "
                                               "strip: the lateral contact position must stay "
                                               "within it.", check="positive", required=True)
