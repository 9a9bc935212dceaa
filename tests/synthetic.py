"""Synthetic stride records with no physics: periodic error signals on a linear clock."""

from __future__ import annotations

import numpy as np

GAIT = np.array([0.6, 0.6, 0.9, 0.0])
N = 600  # samples per stride
T = 0.001  # [s]


def shape(level: float, n: int = N) -> np.ndarray:
    """A periodic (n, 4) error pattern whose form moves with ``level`` (a stand-in for the
    ground): angle errors in rad, speed errors in rad/s."""
    ph = np.arange(n) / n * 2 * np.pi
    a1 = 0.05 * np.sin(ph) + 0.01 * level * np.sin(2 * ph)
    a2 = 0.05 * np.sin(ph + np.pi) + 0.01 * level * np.cos(2 * ph)
    s1 = 1.0 * np.cos(ph) + 0.3 * level * np.cos(3 * ph)
    s2 = 1.0 * np.cos(ph + np.pi) - 0.3 * level * np.sin(3 * ph)
    return np.stack([a1, a2, s1, s2], axis=1)


def make_stride(errors: np.ndarray, gait: np.ndarray = GAIT) -> dict[str, np.ndarray]:
    """A stride record (the channels of info["stride"]) with the given (n, 4) errors."""
    n = len(errors)
    t = np.arange(n) * T
    ref = np.stack([t * 10.0, t * 10.0 + 1.0], axis=1)
    speed = np.full((n, 2), 10.0)
    return {"t": t, "phase": np.arange(n) / n, "hip_angle": ref + errors[:, :2],
            "ref_angle": ref, "hip_speed": speed + errors[:, 2:], "ref_speed": speed,
            "torque": np.zeros((n, 2)), "end_angle": ref[-1] + 10.0 * T + errors[-1, :2],
            "n_valid": n, "gait": np.asarray(gait, float)}


def walk(levels: list[float], strides_each: int, decay: float = 0.1,
         gait: np.ndarray = GAIT) -> tuple[list[dict], list[float]]:
    """Strides over piecewise-constant 'grounds': after each change the error pattern
    converges geometrically (factor ``decay`` per stride) to the new level's pattern."""
    out, truth = [], []
    current = shape(levels[0])
    for lv in levels:
        target = shape(lv)
        for _ in range(strides_each):
            current = target + decay * (current - target)
            out.append(make_stride(current, gait))
            truth.append(lv)
    return out, truth
