"""The named gait library (the env's Discrete action space) and the continuous gait mapping.

Every library gait is checked by ``tests/test_gaits.py`` to reach a steady gait on all five
Table I stiffnesses and near-rigid ground. The library spans a RHex operator's choices: fast
and low-duty, cautious and high-duty, short-sweep, and a runner; which wins depends on the
ground. Steady reward per metre and speed on each ground come from
``experiments/studies/no_preview.py`` (its cells, ``results/no_preview.json``); which clocks swim
where from ``experiments/studies/granular_sweep.py``:

- firm ground (Table I, and ice): ``run`` is best (0.77 reward per metre, 0.87 m/s on k30000);
  on ice ``fast``, ``run`` and ``allround`` are within 0.01 of each other.
- sand: ``run`` swims (0.04 m/s, 12x slower than ``fast``; its feet slide through the grains
  for most of their contact and its belly drags 35% of the time): a stance hip rate of
  about 4.4 rad/s or more (phi_s / t_s) pushes harder than the grains hold. ``fast`` is best
  (0.48 m/s, 0.61 per metre, belly 19% of the time); every other gait walks.
- mud: ``run`` swims (0.04 m/s) and so, nearly, does ``long`` (0.14 m/s): long, deep strokes
  meet the viscous drag and suction longest. ``allround`` is best (0.43 m/s, 0.45 per metre),
  then ``fast`` and ``default``; all walkers ride on the belly half the time or more.

``run`` and ``allround`` come from a grid search of the clock
(``experiments/studies/gait_search.py``), among clocks whose hip rates stay below the motor's 31
rad/s no-load speed, as for every library
gait. ``run`` is a running gait: on k30000 each foot is down for 18% of the cycle and the
robot flies for 64%, at 0.87-0.93 m/s; the leg springs return the bounce and the idle power is
paid over less time, so its cost of transport is about half the walkers'. ``allround`` (high
duty, sweep centred 0.1 rad ahead of vertical) was the best single gait of that search over the
mixed track's grounds; its recirculation (30.8 rad/s) is at the motor's limit.

The last three (library version 2, ``BipedRHex-v2``) are each ground's own best clock of the
same search on today's grounds (``results/gait_search_v1.json``, 320 clocks on all 8 grounds)
among the clocks a library gait must be (``gait_admission.admission``: a steady period-1 gait
with one touchdown per leg on every Table I ground and near-rigid ground, so that the
classifier reads a limit cycle whatever the ground): ``wade`` on sand, +1.0% reward per metre
over ``fast`` there; ``trudge`` on mud, +1.9% over ``allround``; ``glide`` on ice, +2.9% over
``fast``. The five Table I
stiffnesses share ``run``. The grid's unrestricted bests gain 5-10% on those grounds but bounce
on firm ground (two touchdowns per leg, or no period-1 cycle). ``BipedRHex-v1`` offers the
first nine (``V1_GAITS``).
"""

from __future__ import annotations

import math

import numpy as np

from .gait import GAIT_BOUNDS, Gait

DEFAULT_GAIT = "default"

GAIT_LIBRARY: dict[str, Gait] = {
    # name: Gait(t_c [s], duty [-], phi_s [rad], phi_0 [rad]); what each is for, and where it
    # swims (under a third of its own speed on k30000; see above):
    "fast": Gait(0.50, 0.55, 0.90, 0.00),  # quick, low duty: best on sand; swims: nowhere
    "default": Gait(0.60, 0.60, 0.90, 0.00),  # the design notes' checked gait; swims: nowhere
    "long": Gait(0.70, 0.60, 1.15, 0.00),  # long sweep, long stride; swims: mud
    "short": Gait(0.50, 0.60, 0.60, 0.00),  # short sweep, legs near vertical; swims: nowhere
    "slow": Gait(0.75, 0.60, 0.90, 0.00),  # default stride, slower clock; swims: nowhere
    "cautious": Gait(0.90, 0.75, 0.90, 0.00),  # high duty, long double support; swims: nowhere
    "crawl": Gait(1.00, 0.70, 0.70, 0.00),  # slowest, short sweep; swims: nowhere
    # From the grid search of experiments/studies/gait_search.py (see above):
    "run": Gait(0.40, 0.55, 1.50, 0.10),  # running, flight phase: best on firm; swims: sand, mud
    "allround": Gait(0.50, 0.65, 0.90, -0.10),  # best on mud of the first nine; swims: nowhere
    # Library version 2: each ground's best admitted clock on the v1 grounds (see above):
    "wade": Gait(0.50, 0.65, 1.05, 0.10),  # best on sand; swims: mud (0.15 m/s)
    "trudge": Gait(0.50, 0.65, 1.05, -0.10),  # best on mud; swims: nowhere
    "glide": Gait(0.45, 0.60, 0.90, 0.00),  # best on ice; swims: nowhere
}

# The library of BipedRHex-v1 (version 1): its first nine gaits, in this order. Version 2
# (BipedRHex-v2) appends the last three, so a gait's index is the same in both.
V1_GAITS: tuple[str, ...] = ("fast", "default", "long", "short", "slow", "cautious", "crawl",
                             "run", "allround")

# Continuous actions: a in [-1, 1]^4 maps linearly onto these ranges of (t_c, duty, phi_s, phi_0):
# for t_c, duty and phi_s the smallest ranges holding every library gait (tests/test_clock.py
# checks), for phi_0 twice the library's +-0.1 rad; so the continuous space can play whatever
# the discrete one can. It also holds clocks that swim slowly on sand or mud
# (experiments/studies/granular_sweep.py) and clocks faster than the motors can follow: the agent
# learns to avoid them.
CONTINUOUS_RANGES = (
    ("period", 0.40, 1.00, "s"),
    ("duty", 0.55, 0.75, "-"),
    ("sweep", 0.60, 1.50, "rad"),
    ("offset", -0.20, 0.20, "rad"),
)

# A wider clock box (``clock_box=WIDE_CLOCK_BOX``): the one
# ``experiments/studies/continuous_ceilings.py`` searches beside CONTINUOUS_RANGES, where
# the best held clock of every ground but mud earns more (``docs/continuous_control.md``).
WIDE_CLOCK_BOX = {"period": (0.35, 1.00), "duty": (0.45, 0.75), "sweep": (0.60, 1.65),
                  "offset": (-0.30, 0.30)}


def check_clock_box(box) -> tuple[tuple[str, float, float, str], ...]:
    """The env's ``clock_box`` as ranges in CONTINUOUS_RANGES' form: None gives
    CONTINUOUS_RANGES; a mapping {field: (lo, hi)} sets some of period [s], duty [-], sweep
    [rad] and offset [rad] (the others keep CONTINUOUS_RANGES'), each lo < hi inside
    ``gait.GAIT_BOUNDS``. Anything else raises ValueError naming the field."""
    if box is None:
        return CONTINUOUS_RANGES
    if not hasattr(box, "items"):
        raise ValueError(f"clock_box must be None or a mapping {{field: (lo, hi)}} over "
                         f"{[r[0] for r in CONTINUOUS_RANGES]}, got {box!r}")
    fields = {r[0]: r for r in CONTINUOUS_RANGES}
    unknown = sorted(set(box) - set(fields))
    if unknown:
        raise ValueError(f"clock_box: unknown field(s) {unknown}; fields: {list(fields)}")
    out = []
    for name, lo, hi, unit in CONTINUOUS_RANGES:
        if name in box:
            try:
                lo, hi = (float(v) for v in box[name])
            except (TypeError, ValueError):
                raise ValueError(f"clock_box[{name!r}] must be a pair (lo, hi) in {unit}, got "
                                 f"{box[name]!r}") from None
            b_lo, b_hi = GAIT_BOUNDS[name]
            if not (math.isfinite(lo) and math.isfinite(hi) and b_lo <= lo < hi <= b_hi):
                raise ValueError(f"clock_box[{name!r}] = {box[name]!r} {unit}: need finite "
                                 f"lo < hi within [{b_lo}, {b_hi}]")
        out.append((name, lo, hi, unit))
    return tuple(out)


def library(names: tuple[str, ...] | list[str] | None = None) -> tuple[tuple[str, Gait], ...]:
    """(name, Gait) pairs for ``names`` (all library gaits when None); unknown names raise."""
    if names is None:
        return tuple(GAIT_LIBRARY.items())
    if len(names) == 0:
        raise ValueError("gaits: need at least one gait name, got an empty list")
    out = []
    for name in names:
        if name not in GAIT_LIBRARY:
            raise ValueError(f"gaits: unknown gait name {name!r}; known: {list(GAIT_LIBRARY)}")
        out.append((name, GAIT_LIBRARY[name]))
    return tuple(out)


def gait_from_continuous(action: np.ndarray, ranges=CONTINUOUS_RANGES) -> Gait:
    """Map a in [-1, 1]^4 to a Gait over ``ranges`` (t_c, duty, phi_s, phi_0; default
    CONTINUOUS_RANGES, or ``check_clock_box``'s)."""
    values = [lo + (float(a) + 1.0) * 0.5 * (hi - lo)
              for a, (_, lo, hi, _) in zip(action, ranges, strict=True)]
    return Gait(*values)


def continuous_from_gait(gait: Gait | str, ranges=CONTINUOUS_RANGES) -> np.ndarray:
    """The continuous action (float32, in [-1, 1]^4) that plays ``gait`` (a ``Gait`` or the
    name of a library gait): the inverse of ``gait_from_continuous`` over ``ranges`` (to
    float32 rounding). A clock outside the ranges raises ValueError naming the field.

    >>> [round(float(a), 3) for a in continuous_from_gait("default")]
    [-0.333, -0.5, -0.333, 0.0]
    """
    if isinstance(gait, str):
        if gait not in GAIT_LIBRARY:
            raise ValueError(f"unknown gait name {gait!r}; library gaits: {list(GAIT_LIBRARY)}")
        gait = GAIT_LIBRARY[gait]
    if not isinstance(gait, Gait):
        raise TypeError(f"continuous_from_gait: expected a Gait or a library gait's name, got "
                        f"{type(gait).__name__}")
    out = []
    values = (gait.period, gait.duty, gait.sweep, gait.offset)  # Python floats, not float32
    for value, (name, lo, hi, unit) in zip(values, ranges, strict=True):
        tol = 1e-9 * (hi - lo)
        if not lo - tol <= value <= hi + tol:
            raise ValueError(f"gait field {name!r} = {value!r} {unit} is outside the "
                             f"continuous range [{lo}, {hi}]")
        out.append(min(1.0, max(-1.0, 2.0 * (value - lo) / (hi - lo) - 1.0)))
    return np.asarray(out, np.float32)
