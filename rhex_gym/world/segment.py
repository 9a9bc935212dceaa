"""A stretch of ground (``Segment``): the contact law of paper Eq. 7 and its extensions, and
the constants of the tracks built from segments (Table I, near-rigid ground, the random
preset's ranges)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

from .field_docs import document_fields

DEFAULT_GROUND_DAMPING = 100.0  # mu_g [N s/m]; not in the paper, makes contact over-damped

# Near-rigid ground: 33x the stiffest Table I value, damped beyond critical (2 sqrt(k M_f) =
# 447 N s/m) so that a foot lands without bouncing. Sink under the robot's weight: about 0.3 mm.
RIGID_STIFFNESS = 1.0e6  # [N/m]
RIGID_DAMPING = 500.0  # [N s/m]

TABLE1_STIFFNESS = (30000.0, 15000.0, 10000.0, 8000.0, 5000.0)  # [N/m], paper Table I
TABLE1_SEGMENT_LENGTH = 10.0  # [m]
NAMED_SEGMENT_LENGTH = 10.0  # [m], a segment that names a ground and gives no length
# info["terrain"]'s keys: the ground's fields as the contact law uses them (Segment.ground_info)
GROUND_INFO_FIELDS = ("stiffness", "damping", "friction", "bearing", "hardening",
                      "drag_hardening", "viscosity")

# Ranges of the "random" preset (documented in the README and the env docstring).
RANDOM_SEGMENT_COUNT = (3, 8)  # inclusive
RANDOM_SEGMENT_LENGTH = (3.0, 15.0)  # [m], uniform
RANDOM_STIFFNESS_CHOICES = TABLE1_STIFFNESS  # [N/m], drawn uniformly


@document_fields({
    "length": ("m", "the segment's length along the track, > 0"),
    "stiffness": ("N/m", "k_g, the ground's stiffness (paper Eq. 7), > 0"),
    "damping": ("N s/m", "mu_g, the ground's damping (Eq. 7), >= 0"),
    "friction": ("-", "Coulomb coefficient >= 0; None: a foothold that never slips (on "
                 "penetrable ground None means 0: the foot holds sideways only by "
                 "drag_hardening)"),
    "bearing": ("N", "penetrable ground: the vertical load per foot at which the ground "
                "yields at the surface, > 0; None: firm ground that never yields. Beyond it "
                "the footprint sinks plastically and stays"),
    "hardening": ("N/m", "k_z, growth of the yield load with footprint depth, >= 0 (resistive "
                  "force theory)"),
    "drag_hardening": ("N/m", "k_x, growth with depth of the sideways load a planted foot "
                       "holds, >= 0 (only with bearing)"),
    "viscosity": ("N s/m", "c, rate-dependent resistance of viscoplastic ground (mud; only "
                  "with bearing): to penetration, to a sliding foot, to a foot pulled out"),
    "ground": ("-", "the library ground the segment was made from (ground = \"mud\" in a "
               "track file), kept when other fields override some of its values; a name, not "
               "physics: equality and hashing ignore it"),
})
@dataclass(frozen=True)
class Segment:
    """One stretch of ground: the contact law of paper Eq. 7 and its extensions
    (``docs/granular_ground.md``)."""

    length: float
    stiffness: float
    damping: float = DEFAULT_GROUND_DAMPING
    friction: float | None = None
    bearing: float | None = None
    hardening: float = 0.0
    drag_hardening: float = 0.0
    viscosity: float = 0.0
    ground: str | None = field(default=None, compare=False)

    @property
    def penetrable(self) -> bool:
        return self.bearing is not None

    def as_dict(self) -> dict[str, float | None]:
        return {"stiffness": self.stiffness, "damping": self.damping, "friction": self.friction,
                "bearing": self.bearing, "hardening": self.hardening,
                "drag_hardening": self.drag_hardening, "viscosity": self.viscosity}

    def ground_info(self) -> dict[str, float]:
        """The ground as ``info["terrain"]`` gives it: numbers only, the values the contact law
        uses (``contact_law``): friction inf where a foothold never slips (firm ground without
        ``friction``), 0 on penetrable ground without it; bearing inf on firm ground."""
        return dict(zip(GROUND_INFO_FIELDS, self.contact_law(), strict=True))

    def contact_law(self) -> tuple[float, float, float, float, float, float, float]:
        """(k_g, mu_g, mu_c, F_b, k_z, k_x, c) for the substep: inf for 'never' (no slip, no
        yield)."""
        inf = math.inf
        if self.bearing is None:
            return (self.stiffness, self.damping,
                    inf if self.friction is None else self.friction, inf, 0.0, 0.0, 0.0)
        return (self.stiffness, self.damping, 0.0 if self.friction is None else self.friction,
                self.bearing, self.hardening, self.drag_hardening, self.viscosity)


SEGMENT_FIELDS = tuple(f.name for f in fields(Segment) if f.compare)  # the physical fields
PENETRABLE_FIELDS = ("hardening", "drag_hardening", "viscosity")  # need "bearing"
REQUIRED_FIELDS = ("length", "stiffness")
