"""The contact state of N robots' 2N legs as (2, N) arrays, the stride kernel's layout, and
``dynamics.FootContact`` views of one leg (what the reference loop and the single env use).
Leg j of robot r is column r of row j."""

from __future__ import annotations

import math

import numpy as np

from .dynamics import FootContact

# FootContact's fields and defaults, under the kernel's names
LEG_DEFAULTS = {"inc": False, "hx": 0.0, "kg": 0.0, "mug": 0.0, "muc": math.inf,
                "fb": math.inf, "kh": 0.0, "kx": 0.0, "vis": 0.0, "h": 0.0, "yd": False,
                "sl": False, "sw": True, "td": 0}
CONTACT_NAMES = {"inc": "in_contact", "hx": "hold_x", "kg": "stiffness", "mug": "damping",
                 "muc": "friction", "fb": "bearing", "kh": "hardening", "kx": "drag_hardening",
                 "vis": "viscosity", "h": "footprint", "yd": "yielding", "sl": "slipping",
                 "sw": "swung", "td": "touchdowns"}


def _dtype(v) -> type:
    return bool if isinstance(v, bool) else (np.int64 if isinstance(v, int) else np.float64)


def new_legs(n: int) -> dict[str, np.ndarray]:
    """The contact state of n robots' legs at rest, (2, n) arrays by the kernel's names."""
    return {k: np.full((2, n), v, _dtype(v)) for k, v in LEG_DEFAULTS.items()}


def foot_contact(leg: dict[str, np.ndarray], j: int, r: int) -> FootContact:
    """Leg j of robot r, as a FootContact (a copy)."""
    c = FootContact()
    for k, name in CONTACT_NAMES.items():
        v = leg[k][j, r]
        setattr(c, name, bool(v) if v.dtype == bool else (int(v) if k == "td" else float(v)))
    return c


def store_contact(leg: dict[str, np.ndarray], j: int, r: int, c: FootContact) -> None:
    """A FootContact back into leg j of robot r."""
    for k, name in CONTACT_NAMES.items():
        leg[k][j, r] = getattr(c, name)
