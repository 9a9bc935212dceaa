"""Piecewise ground tracks: a sequence of segments along x, each with its own contact law.

A segment carries the ground of paper Eq. 7 (stiffness k_g, damping mu_g) and, optionally, a
Coulomb friction coefficient (absent: the foothold never slips, as in the paper).

Tracks load from TOML (docs/design_notes.md), from Python lists of dicts or Segments, or from a
preset name. A segment may name a ground of the library (``grounds.GROUNDS``) instead of
giving its fields: ``{"ground": "sand", "length": 10.0}`` (TOML: ``ground = "sand"``), with
any field given beside it overriding the library's; a bare name (``"ice"``) or
``"name:length"`` (``"sand:12.5"``) in a list is such a segment (``NAMED_SEGMENT_LENGTH``
metres by default). The presets: ``"table1"`` (paper Table I), ``"uniform:K"`` (100 m at K
N/m), ``"rigid"`` (100 m
of near-rigid ground), ``"mixed"`` (every ground of ``grounds.py``), ``"random"`` (all grounds)
and ``"random-table1"``
(drawn at each reset from the env's RNG, see :func:`random_track`).
"""

from __future__ import annotations

import bisect
import math
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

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


@dataclass(frozen=True)
class Segment:
    """One stretch of ground.

    length: [m] > 0. stiffness: k_g [N/m] > 0. damping: mu_g [N s/m] >= 0.
    friction: Coulomb coefficient >= 0, or None for a foothold that never slips (on
        penetrable ground None means 0: the foot holds sideways only by ``drag_hardening``).
    bearing: penetrable ground: the vertical load per foot [N] > 0 at which the ground yields
        at the surface (None: firm ground that never yields). Beyond it the footprint sinks
        plastically and stays where it is.
    hardening: k_z, growth of the yield load with footprint depth [N/m] >= 0 (resistive force
        theory: granular resistance grows linearly with depth).
    drag_hardening: k_x, growth with depth of the sideways load a planted foot holds [N/m] >= 0
        (RFT's horizontal stress; only with ``bearing``).
    viscosity: c, rate-dependent resistance of viscoplastic ground [N s/m] >= 0 (mud; only with
        ``bearing``): to penetration, to a sliding foot, and to a foot pulled out (suction).
    """

    length: float
    stiffness: float
    damping: float = DEFAULT_GROUND_DAMPING
    friction: float | None = None
    bearing: float | None = None
    hardening: float = 0.0
    drag_hardening: float = 0.0
    viscosity: float = 0.0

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


_FIELDS = tuple(f.name for f in fields(Segment))
PENETRABLE_FIELDS = ("hardening", "drag_hardening", "viscosity")  # need "bearing"
_REQUIRED = ("length", "stiffness")


def _number(index: int, name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"segment {index}: field '{name}' must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"segment {index}: field '{name}' must be finite, got {value!r}")
    return value


def named_ground(index: int, spec: str | Mapping[str, Any]) -> dict[str, Any]:
    """The fields of a segment that names a library ground: ``"name"``, ``"name:length"`` or
    ``{"ground": name, ...}`` (fields given beside the name override the library's)."""
    from .grounds import GROUNDS

    if isinstance(spec, str):
        name, _, length = spec.partition(":")
        spec = {"ground": name} if not length else {"ground": name, "length": length}
        if length:
            try:
                spec["length"] = float(length)
            except ValueError:
                raise ValueError(f"segment {index}: {':'.join((name, length))!r}: the length "
                                 f"after ':' must be a number in m, got {length!r}") from None
    name = spec["ground"]
    if name not in GROUNDS:
        raise ValueError(f"segment {index}: field 'ground' = {name!r} is not a ground of the "
                         f"library; known: {list(GROUNDS)}")
    given = {k: v for k, v in spec.items() if k != "ground"}
    return {"length": NAMED_SEGMENT_LENGTH, **GROUNDS[name], **given}


def make_segment(index: int, spec: Segment | Mapping[str, Any] | str) -> Segment:
    """Validate one segment spec; errors name the segment index, the field and the value."""
    if isinstance(spec, Segment):
        spec = {f: getattr(spec, f) for f in _FIELDS}
    if isinstance(spec, str) or (isinstance(spec, Mapping) and "ground" in spec):
        spec = named_ground(index, spec)
    if not isinstance(spec, Mapping):
        raise ValueError(f"segment {index}: expected a table/dict of fields or a ground name, "
                         f"got {spec!r}")
    unknown = sorted(set(spec) - set(_FIELDS))
    if unknown:
        hint = ("; 'flow_friction' was replaced in BipedRHex-v1 by 'drag_hardening' (k_x, N/m)"
                if "flow_friction" in unknown else "")
        raise ValueError(f"segment {index}: unknown field(s) {unknown}; known: "
                         f"{list(_FIELDS)} or 'ground' (a library ground's name){hint}")
    for name in _REQUIRED:
        if name not in spec:
            raise ValueError(f"segment {index}: missing required field '{name}'")
    length = _number(index, "length", spec["length"])
    stiffness = _number(index, "stiffness", spec["stiffness"])
    damping = _number(index, "damping", spec.get("damping", DEFAULT_GROUND_DAMPING))
    friction = spec.get("friction")
    if friction is not None:
        friction = _number(index, "friction", friction)
    bearing = spec.get("bearing")
    if bearing is not None:
        bearing = _number(index, "bearing", bearing)
    soil = {name: _number(index, name, spec.get(name, 0.0)) for name in PENETRABLE_FIELDS}
    for name, value in (("length", length), ("stiffness", stiffness), ("bearing", bearing)):
        if value is not None and value <= 0:
            raise ValueError(f"segment {index}: field '{name}' must be > 0, got {value!r}")
    for name, value in (("damping", damping), ("friction", friction), *soil.items()):
        if value is not None and value < 0:
            raise ValueError(f"segment {index}: field '{name}' must be >= 0, got {value!r}")
    if bearing is None and any(soil.values()):
        raise ValueError(f"segment {index}: {list(PENETRABLE_FIELDS)} need 'bearing' "
                         "(they describe penetrable ground)")
    return Segment(length, stiffness, damping, friction, bearing, **soil)


class Track:
    """An immutable sequence of segments starting at x = 0.

    Beyond the last segment the last ground continues; before x = 0 the first one.

    >>> t = Track([{"length": 10, "stiffness": 30000}, {"length": 5, "stiffness": 5000}])
    >>> t.length, t.segment_index(12.0), t.segment_at(-1.0).stiffness
    (15.0, 1, 30000.0)
    """

    def __init__(self, segments: Iterable[Segment | Mapping[str, Any]]):
        segs = tuple(make_segment(i, s) for i, s in enumerate(segments))
        if not segs:
            raise ValueError("track: needs at least one segment, got none")
        self.segments: tuple[Segment, ...] = segs
        self.ends: tuple[float, ...] = tuple(np.cumsum([s.length for s in segs]).tolist())

    @property
    def length(self) -> float:
        """Total length [m]."""
        return self.ends[-1]

    @property
    def starts(self) -> tuple[float, ...]:
        return (0.0,) + self.ends[:-1]

    @property
    def compliant_only(self) -> bool:
        """True when every segment is the paper's Eq. 7 ground: no foot can yield or slip."""
        return all(s.bearing is None and s.friction is None for s in self.segments)

    def penetrable_near(self, x: float, reach: float) -> bool:
        """True when penetrable ground lies within ``reach`` [m] of x [m] (the belly's span);
        False for a non-finite x (a diverged body)."""
        if not math.isfinite(x):
            return False
        last = len(self.segments) - 1  # the first ground extends before 0, the last beyond
        return any(s.penetrable and (i == 0 or lo - reach < x) and (i == last or x < hi + reach)
                   for i, (s, lo, hi) in enumerate(zip(self.segments, self.starts, self.ends,
                                                       strict=True)))

    def segment_index(self, x: float) -> int:
        """Index of the segment under position x [m]."""
        return min(bisect.bisect_right(self.ends, x), len(self.segments) - 1)

    def segment_at(self, x: float) -> Segment:
        return self.segments[self.segment_index(x)]

    def to_toml(self) -> str:
        lines = ["# lengths in m, stiffness in N/m, damping in N*s/m, friction: Coulomb"]
        for s in self.segments:
            lines += ["[[segment]]", f"length = {s.length!r}", f"stiffness = {s.stiffness!r}",
                      f"damping = {s.damping!r}"]
            if s.friction is not None:
                lines.append(f"friction = {s.friction!r}")
            if s.bearing is not None:
                lines += [f"bearing = {s.bearing!r}"] + [
                    f"{name} = {getattr(s, name)!r}" for name in PENETRABLE_FIELDS]
            lines.append("")
        return "\n".join(lines)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Track) and self.segments == other.segments

    def __hash__(self) -> int:
        return hash(self.segments)

    def __repr__(self) -> str:
        return f"Track({len(self.segments)} segments, {self.length:g} m)"


def table1_track() -> Track:
    """Paper Table I: five 10 m segments at 30000, 15000, 10000, 8000, 5000 N/m."""
    return Track(Segment(TABLE1_SEGMENT_LENGTH, k) for k in TABLE1_STIFFNESS)


def uniform_track(stiffness: float, length: float = 100.0, **extra: Any) -> Track:
    """One segment of ``length`` m at ``stiffness`` N/m."""
    return Track([{"length": length, "stiffness": stiffness, **extra}])


def random_track(rng: np.random.Generator,
                 count: tuple[int, int] = RANDOM_SEGMENT_COUNT,
                 length: tuple[float, float] = RANDOM_SEGMENT_LENGTH,
                 stiffness: Sequence[float] = RANDOM_STIFFNESS_CHOICES) -> Track:
    """A piecewise track: ``count`` segments (inclusive range), lengths uniform in ``length`` [m],
    stiffnesses drawn from ``stiffness`` [N/m] with neighbours always different."""
    n = int(rng.integers(count[0], count[1] + 1))
    segs, last = [], None
    for _ in range(n):
        choices = [k for k in stiffness if k != last] or list(stiffness)
        k = float(choices[int(rng.integers(len(choices)))])
        segs.append(Segment(float(rng.uniform(*length)), k))
        last = k
    return Track(segs)


def load_track_toml(path: str | Path) -> Track:
    """Load a track file (``[[segment]]`` tables; see docs/design_notes.md)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"track file {path}: not valid TOML: {e}") from None
    unknown = sorted(set(data) - {"segment"})
    if unknown:
        raise ValueError(f"track file {path}: unknown top-level key(s) {unknown}; "
                         "expected only [[segment]] tables")
    segs = data.get("segment")
    if not isinstance(segs, list):
        hint = (" (a single [segment] is one table; each segment needs its own [[segment]], "
                "with double brackets)" if isinstance(segs, dict) else "")
        raise ValueError(f"track file {path}: needs at least one [[segment]] table{hint}")
    try:
        return Track(segs)
    except ValueError as e:  # a segment's field: say which file it is in
        raise ValueError(f"track file {path}: {e}") from None


PRESETS = ("table1", "uniform:K", "rigid", "mixed", "random", "random-table1")
SHIPPED_TRACKS = Path(__file__).resolve().parent / "tracks"  # name.toml: track="name"


def shipped_tracks() -> list[str]:
    """Names of the track files shipped with the package (``track="off_table"``), but those
    a preset of the same name stands for (table1.toml is the ``table1`` preset as a file)."""
    return sorted(p.stem for p in SHIPPED_TRACKS.glob("*.toml") if p.stem not in PRESETS)


def resolve_track(spec: Any) -> Track | str:
    """A Track from a preset name, a TOML path, a Track or a list of segments.

    Returns ``"random"`` (all grounds) and ``"random-table1"`` (Table I stiffnesses only)
    unchanged: the env draws a new track at each reset.
    """
    if isinstance(spec, Track):
        return spec
    if isinstance(spec, (str, Path)):
        s = str(spec)
        if s == "table1":
            return table1_track()
        if s in ("random", "random-table1"):
            return s
        if s == "mixed":
            from .grounds import mixed_track

            return mixed_track()
        if s == "rigid":
            return uniform_track(RIGID_STIFFNESS, damping=RIGID_DAMPING)
        if s.startswith("uniform:"):
            try:
                k = float(s.split(":", 1)[1])
            except ValueError:
                raise ValueError(f"track: preset 'uniform:K' needs a number K in N/m, "
                                 f"got {s!r}") from None
            return uniform_track(k)
        if s.endswith(".toml"):
            return load_track_toml(s)
        if s in shipped_tracks():
            return load_track_toml(SHIPPED_TRACKS / f"{s}.toml")
        raise ValueError(f"track: unknown preset or file {s!r}; presets: {list(PRESETS)}, "
                         f"shipped tracks: {shipped_tracks()}, or a path ending in .toml")
    if isinstance(spec, Sequence):
        return Track(spec)
    raise ValueError(f"track: expected a preset name, a .toml path, a Track or a list of "
                     f"segments, got {type(spec).__name__}")
