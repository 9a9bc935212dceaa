"""Synthetic joint logs of a clock-driven robot on grounds of different stiffness, for tests
and for the offline study (``experiments/studies/offline_logs.py``).

Each of C joints is a PD-controlled joint (inertia J, gains k_p, b_p) loaded by the ground
(stiffness k_g, damping b_g), driven by a periodic clock reference of H harmonics; joint c
lags joint 0 by c/C of a cycle (a gait). The joint follows the linear response
G(s) = (k_p + b_p s) / (J s^2 + (b_p + b_g) s + k_p + k_g) of each harmonic: the ground
shapes the limit cycle, which is the dynamic coupling the classifier reads (paper Section II).
The grounds' stiffness is log-spaced from 0.1 to 10 k_p, with damping ratio 0.2.

What a log does not tell: the clock's start (a random phase), the exact period (jitter), the
amplitude (a per-log gain) and sensor noise (white, a fraction of each channel's spread).
"""

from __future__ import annotations

import numpy as np

from .io import JointLog

J, K_P, B_P = 1.0, (2 * np.pi * 2.5) ** 2, 2 * 0.3 * 2 * np.pi * 2.5  # the joint: 2.5 Hz
HARMONICS = 4


def ground_stiffness(grounds: int) -> np.ndarray:
    """k_g of each synthetic ground [N m/rad]: log-spaced over 0.1 .. 10 k_p."""
    return K_P * np.logspace(-1, 1, grounds)


def joint_response(t: np.ndarray, period: float, k_g: float, channels: int,
                   start_phase: float) -> np.ndarray:
    """(n, C) joint angles [rad] on ground k_g (module docstring)."""
    b_g = 2 * 0.2 * np.sqrt(k_g * J)
    out = np.zeros((len(t), channels))
    for h in range(1, HARMONICS + 1):
        w = 2 * np.pi * h / period
        s = 1j * w
        g = (K_P + B_P * s) / (J * s * s + (B_P + b_g) * s + K_P + k_g)
        for c in range(channels):
            phase = 2 * np.pi * h * (t / period + start_phase - c / channels)
            out[:, c] += (np.abs(g) / h) * np.cos(phase + np.angle(g))
    return out


def synthetic_log(ground: int, grounds: int = 8, channels: int = 3, rate: float = 20.0,
                  strides: float = 3.0, period: float = 1.0, noise: float = 0.05,
                  jitter: float = 0.02, rng: np.random.Generator | None = None,
                  phase_channel: bool = False) -> JointLog:
    """One log of ``strides`` strides at ``rate`` [Hz] on ground ``ground`` of ``grounds``;
    ``noise``: sensor noise as a fraction of each channel's spread; ``jitter``: the relative
    spread of the period and gain between logs."""
    rng = rng or np.random.default_rng()
    p = period * (1 + jitter * rng.standard_normal())
    t = np.arange(int(np.ceil(strides * p * rate)) + 1) / rate
    start = rng.uniform()
    x = joint_response(t, p, float(ground_stiffness(grounds)[ground]), channels, start)
    x *= 1 + jitter * rng.standard_normal()
    x += noise * x.std(axis=0) * rng.standard_normal(x.shape)
    phase = (t / p + start) % 1.0 if phase_channel else None
    return JointLog(t, x, tuple(f"q{c}" for c in range(channels)), phase=phase,
                    label=f"g{ground}", source=f"synthetic:g{ground}:{rng.integers(1 << 30)}")


def synthetic_logs(per_ground: int, seed: int = 0, grounds: int = 8,
                   strides: tuple[float, float] = (3.0, 5.0), **kwargs) -> list[JointLog]:
    """``per_ground`` logs of every ground, of a uniform number of strides in ``strides``."""
    rng = np.random.default_rng(seed)
    return [synthetic_log(g, grounds, strides=float(rng.uniform(*strides)), rng=rng, **kwargs)
            for g in range(grounds) for _ in range(per_ground)]
