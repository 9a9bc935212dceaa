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
from pathlib import Path
from typing import Any

import numpy as np

from .grounds import GROUNDS, MIXED_SEQUENCE, ground_segment
from .segment import (  # noqa: F401 (a track's segments and constants, as rhex_gym.world.track's)
    DEFAULT_GROUND_DAMPING,
    GROUND_INFO_FIELDS,
    NAMED_SEGMENT_LENGTH,
    PENETRABLE_FIELDS,
    RANDOM_SEGMENT_COUNT,
    RANDOM_SEGMENT_LENGTH,
    RANDOM_STIFFNESS_CHOICES,
    REQUIRED_FIELDS,
    RIGID_DAMPING,
    RIGID_STIFFNESS,
    SEGMENT_FIELDS,
    TABLE1_SEGMENT_LENGTH,
    TABLE1_STIFFNESS,
    Segment,
)


def _number(index: int, name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"segment {index}: field '{name}' must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"segment {index}: field '{name}' must be finite, got {value!r}")
    return value


def named_ground(index: int, spec: str | Mapping[str, Any]) -> tuple[str, dict[str, Any]]:
    """(name, fields) of a segment that names a library ground: ``"name"``, ``"name:length"``
    or ``{"ground": name, ...}`` (fields given beside the name override the library's)."""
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
    return name, {"length": NAMED_SEGMENT_LENGTH, **GROUNDS[name], **given}


def make_segment(index: int, spec: Segment | Mapping[str, Any] | str) -> Segment:
    """Validate one segment spec; errors name the segment index, the field and the value."""
    if isinstance(spec, Segment):
        spec = {f: getattr(spec, f) for f in SEGMENT_FIELDS} | (
            {"ground": spec.ground} if spec.ground is not None else {})
    ground = None
    if isinstance(spec, str) or (isinstance(spec, Mapping) and "ground" in spec):
        ground, spec = named_ground(index, spec)
    if not isinstance(spec, Mapping):
        raise ValueError(f"segment {index}: expected a table/dict of fields or a ground name, "
                         f"got {spec!r}")
    unknown = sorted(set(spec) - set(SEGMENT_FIELDS))
    if unknown:
        hint = ("; 'flow_friction' was replaced in BipedRHex-v1 by 'drag_hardening' (k_x, N/m)"
                if "flow_friction" in unknown else "")
        raise ValueError(f"segment {index}: unknown field(s) {unknown}; known: "
                         f"{list(SEGMENT_FIELDS)} or 'ground' (a library ground's name){hint}")
    for name in REQUIRED_FIELDS:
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
    return Segment(length, stiffness, damping, friction, bearing, **soil, ground=ground)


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
            lines += ["[[segment]]"] + ([f"ground = {s.ground!r}"] if toml_keeps_name(s) else [])
            lines += [f"length = {s.length!r}", f"stiffness = {s.stiffness!r}",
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


def toml_keeps_name(seg: Segment) -> bool:
    """Whether ``Track.to_toml`` may write the segment's ground name: TOML has no None, so a
    field left out is filled from the named ground on reload; the name is written only where
    that fills nothing the segment does not have."""
    if seg.ground not in GROUNDS:
        return False
    return all(GROUNDS[seg.ground].get(k) is None for k in ("friction", "bearing")
               if getattr(seg, k) is None)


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


# Track seeds of the random presets: the env draws each episode's track seed from the training
# range; held-out tracks (evaluation) take seeds from the range above it, so the two sets of
# tracks cannot meet.
TRAIN_TRACK_SEEDS = 2**30  # training: track seeds 0 .. 2^30 - 1
HELDOUT_TRACK_SEED0 = 2**30  # held-out track k: seed 2^30 + k


def track_from_seed(preset: str, seed: int) -> Track:
    """The track of a random preset ("random": all grounds; "random-table1": Table I
    stiffnesses) for one track seed."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"track_seed must be an int >= 0, got {seed!r}")
    rng = np.random.default_rng(int(seed))
    if preset == "random":
        return random_ground_track(rng)
    if preset == "random-table1":
        return random_track(rng)
    raise ValueError(f"track_seed needs a random track preset ('random', 'random-table1'), "
                     f"got {preset!r}")


def heldout_track_seed(k: int) -> int:
    """The track seed of held-out track k (k >= 0): outside the training range."""
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 0 <= k < 2**30:
        raise ValueError(f"held-out track index must be an int in [0, 2^30), got {k!r}")
    return HELDOUT_TRACK_SEED0 + int(k)


OOD_TRACK_SEED0 = 2**31  # out-of-distribution track k: seed 2^31 + k (neither range above)
OOD_SEGMENT_LENGTH = (1.0, 3.0)  # [m]: shorter than the random preset's 3-15 m
OOD_SEGMENT_COUNT = (10, 20)  # inclusive


def ood_segment(rng: np.random.Generator, length: float) -> Segment:
    """A ground the library does not have: a compliant stiffness between Table I's (log-uniform
    in 5000-30000 N/m), a soil between sand and mud (each field uniform between theirs), or a
    slippery ground of friction 0.1-0.3 (ice: 0.15)."""
    kind = int(rng.integers(3))
    if kind == 0:
        lo, hi = np.log(min(TABLE1_STIFFNESS)), np.log(max(TABLE1_STIFFNESS))
        k = float(np.exp(rng.uniform(lo, hi)))
        return Segment(length=length, stiffness=k)
    if kind == 1:
        sand, mud = GROUNDS["sand"], GROUNDS["mud"]
        w = float(rng.uniform())
        soil = {f: (1 - w) * sand.get(f, 0.0) + w * mud.get(f, 0.0)
                for f in ("bearing", "hardening", "drag_hardening", "viscosity")}
        return Segment(length=length, stiffness=sand["stiffness"], **soil)
    return Segment(length=length, stiffness=GROUNDS["ice"]["stiffness"],
                   friction=float(rng.uniform(0.1, 0.3)))


def ood_track(k: int) -> Track:
    """Out-of-distribution track k (k >= 0), from seed 2^31 + k: 10-20 segments of 1-3 m of
    ``ood_segment`` grounds (the evaluation's unseen grounds and lengths)."""
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 0 <= k < 2**30:
        raise ValueError(f"out-of-distribution track index must be an int in [0, 2^30), got "
                         f"{k!r}")
    rng = np.random.default_rng(OOD_TRACK_SEED0 + int(k))
    n = int(rng.integers(OOD_SEGMENT_COUNT[0], OOD_SEGMENT_COUNT[1] + 1))
    return Track(ood_segment(rng, float(rng.uniform(*OOD_SEGMENT_LENGTH))) for _ in range(n))


def mixed_track() -> Track:
    return Track(ground_segment(n, length) for n, length in MIXED_SEQUENCE)


def random_ground_track(rng: np.random.Generator, names: tuple[str, ...] = tuple(GROUNDS),
                        count: tuple[int, int] = RANDOM_SEGMENT_COUNT,
                        length: tuple[float, float] = RANDOM_SEGMENT_LENGTH) -> Track:
    """Segments drawn from the named grounds, neighbours different (the "random" preset)."""
    n = int(rng.integers(count[0], count[1] + 1))
    segs, last = [], None
    for _ in range(n):
        choices = [g for g in names if g != last] or list(names)
        g = choices[int(rng.integers(len(choices)))]
        segs.append(ground_segment(g, float(rng.uniform(*length))))
        last = g
    return Track(segs)
