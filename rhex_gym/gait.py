"""Buehler-clock gaits (Saranli, Buehler and Koditschek 2001) and the gait library.

A gait is the clock: period t_c, stance duration t_s = duty * t_c, stance sweep phi_s and
stance offset phi_0. The reference hip angle sweeps phi_s slowly during the stance phase and
the remaining 2 pi - phi_s quickly during recirculation. The second tripod runs the same
profile t_c / 2 later (pi out of phase).

Hip-angle convention: phi = 0 is the leg pointing straight down; phi grows as the foot moves
backwards relative to the hip (the direction the legs turn when the robot walks to +x).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class Gait:
    """One Buehler-clock setting."""

    period: float  # t_c [s]
    duty: float  # t_s / t_c [-]; > 0.5 means double support (walking)
    sweep: float  # phi_s [rad], hip angle swept during stance
    offset: float = 0.0  # phi_0 [rad], centre of the stance sweep

    def __post_init__(self) -> None:
        checks = {
            "period": (self.period, 0.05, 5.0),
            "duty": (self.duty, 0.05, 0.95),
            "sweep": (self.sweep, 0.05, math.pi),
            "offset": (self.offset, -math.pi / 2, math.pi / 2),
        }
        for name, (value, lo, hi) in checks.items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and lo <= value <= hi):
                raise ValueError(f"Gait.{name} must be a finite number in [{lo}, {hi}], "
                                 f"got {value!r}")

    @property
    def stance_time(self) -> float:
        """t_s [s]."""
        return self.duty * self.period

    @property
    def stance_rate(self) -> float:
        """Slow-phase hip speed phi_s / t_s [rad/s]."""
        return self.sweep / self.stance_time

    @property
    def recirculation_rate(self) -> float:
        """Fast-phase hip speed (2 pi - phi_s) / (t_c - t_s) [rad/s]."""
        return (TWO_PI - self.sweep) / (self.period - self.stance_time)

    def as_array(self) -> np.ndarray:
        """(t_c, duty, phi_s, phi_0) as float32, the order used in observations."""
        return np.array([self.period, self.duty, self.sweep, self.offset], dtype=np.float32)


def clock_reference(t: float, gait: Gait) -> tuple[float, float]:
    """Reference hip angle [rad, continuous] and speed [rad/s] of the first tripod at clock time t.

    The clock reset (t = 0 mod t_c) is the start of the first tripod's stance:
    phi_ref(0) = phi_0 - phi_s / 2. The returned angle grows by 2 pi per period.
    """
    n, tau = divmod(t, gait.period)
    start = gait.offset - 0.5 * gait.sweep + TWO_PI * n
    if tau < gait.stance_time:
        return start + gait.stance_rate * tau, gait.stance_rate
    return start + gait.sweep + gait.recirculation_rate * (tau - gait.stance_time), \
        gait.recirculation_rate


def wrap_angle(a: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (a + math.pi) % TWO_PI - math.pi


@dataclass(frozen=True)
class ClockTable:
    """The reference of both tripods at every substep of one stride (no clock drift: the clock
    is an integer substep counter, DESIGN.md pitfall).

    ``angle[j][i]`` is leg j's reference angle at substep i, wrapped to [-pi, pi);
    ``speed[j][i]`` its reference speed; ``angle_unwrapped`` (2, n) for traces.
    """

    n_substeps: int
    angle: tuple[tuple[float, ...], tuple[float, ...]]
    speed: tuple[tuple[float, ...], tuple[float, ...]]
    angle_unwrapped: np.ndarray
    phase: np.ndarray  # (n,) clock phase in [0, 1) of the first tripod


def build_clock_table(gait: Gait, dt: float, period_quantum: int = 1) -> ClockTable:
    """Tabulate the Buehler clock for both tripods over one stride.

    ``period_quantum``: the stride length in substeps is rounded to a multiple of this (so that
    a stride holds a whole number of trace samples).
    """
    n = max(period_quantum, period_quantum * round(gait.period / dt / period_quantum))
    n_stance = min(n - 1, max(1, round(gait.stance_time / dt)))
    t_c, t_s = n * dt, n_stance * dt
    slow = gait.sweep / t_s
    fast = (TWO_PI - gait.sweep) / (t_c - t_s)
    i = np.arange(n)
    angles, speeds = [], []
    for shift in (0, n // 2):
        k = (i + n - shift) % n  # substeps since this tripod's stance began
        tau = k * dt
        in_stance = k < n_stance
        ang = np.where(in_stance, slow * tau, gait.sweep + fast * (tau - t_s))
        ang = ang + gait.offset - 0.5 * gait.sweep
        if shift:
            # The second tripod is half a revolution ahead in the same stride.
            ang = np.where(k >= shift, ang, ang + TWO_PI)
        angles.append(ang)
        speeds.append(np.where(in_stance, slow, fast))
    unwrapped = np.stack(angles)
    wrapped = (unwrapped + math.pi) % TWO_PI - math.pi
    return ClockTable(
        n_substeps=n,
        angle=(tuple(wrapped[0].tolist()), tuple(wrapped[1].tolist())),
        speed=(tuple(speeds[0].tolist()), tuple(speeds[1].tolist())),
        angle_unwrapped=unwrapped,
        phase=i / n,
    )
