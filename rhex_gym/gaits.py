"""The named gait library (the env's Discrete action space) and the continuous gait mapping.

Every library gait is checked by ``tests/test_gaits.py`` to reach a unique steady gait on all
five Table I stiffnesses. Recirculation rates stay below about 0.75 w_nl (DESIGN.md pitfall).
"""

from __future__ import annotations

import numpy as np

from .gait import Gait

DEFAULT_GAIT = "default"

GAIT_LIBRARY: dict[str, Gait] = {
    # name: Gait(t_c [s], duty [-], phi_s [rad], phi_0 [rad])
    "default": Gait(0.60, 0.60, 0.90, 0.00),  # DESIGN.md's checked gait
    "slow": Gait(0.75, 0.60, 0.90, 0.00),  # same stride, longer period: cheaper, slower
    "long": Gait(0.70, 0.60, 1.15, 0.00),  # longer sweep: longer stride
    "short": Gait(0.50, 0.60, 0.60, 0.00),  # short, quick steps
    "brisk": Gait(0.55, 0.60, 0.90, 0.00),  # faster clock, same sweep
}

# Continuous actions: a in [-1, 1]^4 maps linearly onto these ranges of (t_c, duty, phi_s, phi_0).
CONTINUOUS_RANGES = (
    ("period", 0.50, 0.80, "s"),
    ("duty", 0.55, 0.70, "-"),
    ("sweep", 0.60, 1.20, "rad"),
    ("offset", -0.20, 0.20, "rad"),
)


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


def gait_from_continuous(action: np.ndarray) -> Gait:
    """Map a in [-1, 1]^4 to a Gait over CONTINUOUS_RANGES (t_c, duty, phi_s, phi_0)."""
    values = [lo + (float(a) + 1.0) * 0.5 * (hi - lo)
              for a, (_, lo, hi, _) in zip(action, CONTINUOUS_RANGES, strict=True)]
    return Gait(*values)
