"""The library of grounds: the paper's five Table I stiffnesses, and grounds beyond the paper
where the right gait differs (granular, viscoplastic and slippery ground).

Each ground is a set of segment properties (see ``track.Segment``):

| name | k_g [N/m] | mu_g [N s/m] | friction | F_b [N] | k_z [N/m] | k_x [N/m] | c [N s/m] | like |
|---|---|---|---|---|---|---|---|---|
| k30000 ... k5000 | Table I | 100 | never slips | - | - | - | - | paper Table I |
| sand | 30000 | 100 | 0 | 0.41 | 406.4 | 49.6 | 0 | loosely packed poppy seeds |
| mud | 30000 | 100 | 0 | 2.98 | 252.0 | 30.8 | 3.61 | soft, saturated mud |
| ice | 30000 | 100 | 0.15 | - | - | - | - | wet ice, polished floor |

**Sand** is resistive force theory (RFT; Li, Zhang and Goldman, Science 339:1408, 2013): the
stress on an intruding surface element grows linearly with depth from zero at the surface,
sigma = alpha |z|, and does not depend on speed at these speeds. For a horizontal plate in
loosely packed poppy seeds (the 1 mm seeds SandBot ran on: Li et al., PNAS 106:3029, 2009)
their Table S2 gives alpha_z = 0.254 N/cm^3 pushed down and alpha_x = 0.031 N/cm^3 dragged
sideways. A foot is such a plate of A = 16 cm^2 per virtual leg (a tripod of three feet of
about 5 cm^2, RHex-class legs), so the yield load grows by k_z = alpha_z A = 406 N/m of depth
and a planted foot holds sideways up to k_x d, k_x = alpha_x A = 50 N/m. RFT is a continuum
law down to about a grain diameter: the load at the surface is F_b = k_z x 1 mm = 0.41 N.
The robot weighs 25 N, so a foot in single support sinks about 6 cm and holds about 3 N
sideways, against the hip's 40 N of stall force at the foot: a gait whose stance pushes
harder than that slides its feet through the grains and swims, as SandBot does above a
critical limb frequency.

**Mud** is viscoplastic (Bingham: tau = tau_y + eta dgamma/dt; O'Brien and Julien 1988 find
tau_y and eta each spanning three orders of magnitude with sediment concentration). Values for
a soft mud, assumed within those ranges rather than measured: yield stress tau_y = 300 Pa,
giving the surface load of a deep circular footing F_b = N_c tau_y A with N_c = 6.2
(Skempton 1951): 2.98 N; plastic viscosity eta = 20 Pa s, giving a plate's Stokes drag
c = 8 eta a (a disc of radius a = sqrt(A / pi) moving broadside): 3.61 N s/m, against
penetration, against a sliding foot and against a foot pulled out (suction); and the
depth-hardening of the saturated grains, which bear by their buoyant weight, taken as 0.62 of
the sand's ((rho_s - rho_w) / rho_s for quartz, 2.65 g/cm^3): k_z = 250 N/m, k_x = 31 N/m.

Over penetrable ground the body's belly rests on the medium when it sinks that far
(``params.RobotParams``, ``dynamics.belly_force``). Nothing here ends an episode: a wrong gait
is slow, not fatal (``experiments/studies/granular_sweep.py`` measures which gait swims where).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from .segment import GROUND_INFO_FIELDS, TABLE1_STIFFNESS, Segment

# Sand: RFT for loosely packed poppy seeds (Li, Zhang and Goldman 2013, Table S2), per foot.
FOOT_AREA = 16e-4  # A [m^2] per virtual leg (three feet of about 5 cm^2)
GRAIN_DIAMETER = 1e-3  # [m], poppy seeds
SAND_ALPHA_Z = 0.254e6  # [N/m^3], horizontal plate pushed down
SAND_ALPHA_X = 0.031e6  # [N/m^3], horizontal plate dragged sideways
SAND_HARDENING = round(SAND_ALPHA_Z * FOOT_AREA, 1)  # k_z [N/m]: 406.4
SAND_DRAG_HARDENING = round(SAND_ALPHA_X * FOOT_AREA, 1)  # k_x [N/m]: 49.6
SAND_BEARING = round(SAND_HARDENING * GRAIN_DIAMETER, 2)  # F_b [N]: 0.41
# Mud: Bingham viscoplastic, soft mud (assumed values, see the module docstring).
MUD_YIELD_STRESS = 300.0  # tau_y [Pa]
MUD_PLASTIC_VISCOSITY = 20.0  # eta [Pa s]
BEARING_FACTOR = 6.2  # N_c, deep circular footing (Skempton 1951)
BUOYANT_FRACTION = 0.62  # (rho_s - rho_w) / rho_s, quartz grains in water
MUD_BEARING = round(BEARING_FACTOR * MUD_YIELD_STRESS * FOOT_AREA, 2)  # F_b [N]: 2.98
MUD_VISCOSITY = round(8.0 * MUD_PLASTIC_VISCOSITY * math.sqrt(FOOT_AREA / math.pi), 2)  # c: 3.61
MUD_HARDENING = round(BUOYANT_FRACTION * SAND_HARDENING, 1)  # k_z [N/m]: 252.0
MUD_DRAG_HARDENING = round(BUOYANT_FRACTION * SAND_DRAG_HARDENING, 1)  # k_x [N/m]: 30.8

GROUNDS: dict[str, dict[str, Any]] = {
    **{f"k{k:.0f}": {"stiffness": k} for k in TABLE1_STIFFNESS},
    "sand": {"stiffness": 30000.0, "bearing": SAND_BEARING, "hardening": SAND_HARDENING,
             "drag_hardening": SAND_DRAG_HARDENING},
    "mud": {"stiffness": 30000.0, "bearing": MUD_BEARING, "hardening": MUD_HARDENING,
            "drag_hardening": MUD_DRAG_HARDENING, "viscosity": MUD_VISCOSITY},
    "ice": {"stiffness": 30000.0, "friction": 0.15},
}

# The "mixed" preset: one fixed track through every ground, like Table I for this set.
MIXED_SEQUENCE = (("k30000", 8.0), ("sand", 8.0), ("k15000", 6.0), ("ice", 8.0),
                  ("k8000", 6.0), ("mud", 8.0), ("k10000", 6.0), ("k5000", 6.0))
MIXED_SHORTEST = min(length for _, length in MIXED_SEQUENCE)  # [m], the mixed track's shortest


def ground_segment(name: str, length: float) -> Segment:
    """A segment of ``length`` [m] of the library ground ``name`` (a key of ``GROUNDS``).

    >>> ground_segment("ice", 8.0).friction
    0.15
    """
    if name not in GROUNDS:
        raise ValueError(f"unknown ground {name!r}; known: {list(GROUNDS)}")
    return Segment(length=length, **GROUNDS[name])


def _law(ground: Segment | Mapping[str, Any]) -> tuple[float, ...]:
    if isinstance(ground, Segment):
        return ground.contact_law()
    if not isinstance(ground, Mapping):
        raise TypeError(f"ground_name: expected a Segment or a mapping of its ground fields "
                        f"(info['terrain']), got {type(ground).__name__}")
    missing = [k for k in GROUND_INFO_FIELDS if k not in ground]
    if missing:
        raise ValueError(f"ground_name: the mapping lacks {missing}; it needs "
                         f"{list(GROUND_INFO_FIELDS)} (info['terrain'])")
    return tuple(float(ground[k]) for k in GROUND_INFO_FIELDS)


def ground_name(ground: Segment | Mapping[str, Any]) -> str:
    """The library name of a ground (a key of ``GROUNDS``), or 'custom'.

    ``ground``: a ``Segment``, or the env's ``info["terrain"]`` (the fields as the contact law
    uses them, ``Segment.ground_info``). Two grounds with the same contact law have the same
    name (a friction of inf is a foothold that never slips). A segment made from a library
    ground with some fields overridden (``Segment.ground``) keeps that ground's name, however
    far the overrides go: the name is the user's (``ground_overrides`` gives what differs). A
    mapping carries no name, so ``info["terrain"]`` of an overridden ground reads 'custom'.

    >>> ground_name({"stiffness": 30000.0, "damping": 100.0, "friction": math.inf,
    ...              "bearing": math.inf, "hardening": 0.0, "drag_hardening": 0.0,
    ...              "viscosity": 0.0})
    'k30000'
    """
    law = _law(ground)
    for name, props in GROUNDS.items():
        if Segment(1.0, **props).contact_law() == law:
            return name
    if isinstance(ground, Segment) and ground.ground in GROUNDS:
        return ground.ground
    return "custom"


def ground_overrides(seg: Segment) -> dict[str, float | None]:
    """The fields in which a segment made from a library ground (``Segment.ground``) differs
    from it; {} for a library ground as it is or a segment given by its fields alone.

    >>> from rhex_gym.world.track import make_segment
    >>> ground_overrides(make_segment(0, {"ground": "mud", "viscosity": 2.0}))
    {'viscosity': 2.0}
    """
    if seg.ground not in GROUNDS:
        return {}
    base = Segment(seg.length, **GROUNDS[seg.ground]).as_dict()
    return {k: v for k, v in seg.as_dict().items() if base[k] != v}


def ground_label(seg: Segment) -> str:
    """A segment's ground as a reader sees it: its name, and the fields it overrides
    (``"mud (viscosity=2)"``); a custom ground with its stiffness and the fields it sets
    (``"custom (stiffness=30000, friction=0.8)"``)."""
    name = ground_name(seg)
    extra = ground_overrides(seg) if name == seg.ground else {}
    if name == "custom":
        plain = Segment(seg.length, seg.stiffness).as_dict()
        extra = {"stiffness": seg.stiffness} | {
            k: v for k, v in seg.as_dict().items() if v != plain[k] and v is not None}
    if not extra:
        return name
    return f"{name} ({', '.join(f'{k}={_value(v)}' for k, v in extra.items())})"


def _value(v) -> str:
    return "None" if v is None else f"{v:g}"


def privileged_values(seg) -> tuple[float, float, float, float]:
    """The ``observation.PRIVILEGED_FIELDS`` of a segment: log10 stiffness, bearing (0: firm),
    hardening, friction (2: never slips; at most 2)."""
    return (math.log10(seg.stiffness), 0.0 if seg.bearing is None else seg.bearing,
            seg.hardening, 2.0 if seg.friction is None else min(seg.friction, 2.0))
