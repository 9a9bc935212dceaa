"""The library of grounds: the paper's five Table I stiffnesses, and grounds beyond the paper
where the right gait differs (penetrable and slippery ground).

Each ground is a set of segment properties (see ``track.Segment``):

| name | k_g [N/m] | mu_g [N s/m] | friction | bearing F_b [N] | hardening k_p [N/m] | like |
|---|---|---|---|---|---|---|
| k30000 ... k5000 | Table I | 100 | never slips | - | - | paper Table I |
| sand | 30000 | 100 | never slips | 25 | 250 | loose dry sand, poppy seeds |
| mud | 30000 | 100 | never slips | 18 | 250 | wet mud, soft snow |
| ice | 30000 | 100 | 0.15 | - | - | wet ice, polished floor |

Penetrable ground: a foot sinks while its load exceeds F_b + k_p depth (resistance growing
with depth as in resistive-force theory, Li, Zhang and Goldman 2013), the footprint staying
where it is; sideways the yielding medium holds the foot only with its flow friction 0.4. The
robot weighs 25 N, so a foot in single support yields on both; a footprint deeper than 5 cm
bogs the robot down. F_b is set between the peak foot loads of the library's gaits, so that
the gaits split (measured by experiments/gait_sweep.py): on sand the quick low-duty walker
``fast`` and the runner ``run`` bog down, the others' footprints staying at 0.9-3.3 cm (17 mm
or more from the limit); on mud those two and ``default`` and ``long`` bog down, and the
others' footprints reach 3.9-4.8 cm, close to the limit (2-11 mm; ``crawl`` 48 mm and
``allround`` 47 mm are the edge cells).
With 25 N over a SandBot-sized foot of a few cm^2 these are bearing pressures of tens of kPa,
in the range of loose sand and soft mud (SandBot, Li et al. PNAS 2009).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .track import RANDOM_SEGMENT_COUNT, RANDOM_SEGMENT_LENGTH, TABLE1_STIFFNESS, Segment, Track

GROUNDS: dict[str, dict[str, Any]] = {
    **{f"k{k:.0f}": {"stiffness": k} for k in TABLE1_STIFFNESS},
    "sand": {"stiffness": 30000.0, "bearing": 25.0, "hardening": 250.0},
    "mud": {"stiffness": 30000.0, "bearing": 18.0, "hardening": 250.0},
    "ice": {"stiffness": 30000.0, "friction": 0.15},
}

# The "mixed" preset: one fixed track through every ground, like Table I for this set.
MIXED_SEQUENCE = (("k30000", 8.0), ("sand", 8.0), ("k15000", 6.0), ("ice", 8.0),
                  ("k8000", 6.0), ("mud", 8.0), ("k10000", 6.0), ("k5000", 6.0))
MIXED_SHORTEST = min(length for _, length in MIXED_SEQUENCE)  # [m], the mixed track's shortest


def ground_segment(name: str, length: float) -> Segment:
    if name not in GROUNDS:
        raise ValueError(f"unknown ground {name!r}; known: {list(GROUNDS)}")
    return Segment(length=length, **GROUNDS[name])


def ground_name(segment: Segment) -> str:
    """The library name of a segment's ground, or 'custom'."""
    for name, props in GROUNDS.items():
        if all(getattr(segment, k) == v for k, v in props.items()) and \
                (segment.bearing is None) == ("bearing" not in props) and \
                (segment.friction is None) == ("friction" not in props):
            return name
    return "custom"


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
