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

from .field_docs import document_fields

TWO_PI = 2.0 * math.pi


# the range of each field a Gait accepts (period [s], duty [-], sweep [rad], offset [rad])
GAIT_BOUNDS = {"period": (0.05, 5.0), "duty": (0.05, 0.95), "sweep": (0.05, math.pi),
               "offset": (-math.pi / 2, math.pi / 2)}


@document_fields({
    "period": ("s", "t_c, the clock's period: one stride"),
    "duty": ("-", "t_s / t_c, the share of the period in stance; > 0.5 means double support"),
    "sweep": ("rad", "phi_s, the hip angle swept during stance"),
    "offset": ("rad", "phi_0, the centre of the stance sweep"),
})
@dataclass(frozen=True)
class Gait:
    """One Buehler-clock setting (paper Section III-B; bounds: ``GAIT_BOUNDS``)."""

    period: float  # t_c [s]
    duty: float  # t_s / t_c [-]; > 0.5 means double support (walking)
    sweep: float  # phi_s [rad], hip angle swept during stance
    offset: float = 0.0  # phi_0 [rad], centre of the stance sweep

    def __post_init__(self) -> None:
        for name, (lo, hi) in GAIT_BOUNDS.items():
            value = getattr(self, name)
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


def _reference(k: np.ndarray, n: int, n_stance: int, dt: float, gait: Gait,
               shift: int) -> tuple[np.ndarray, np.ndarray]:
    """Continuous reference angle of the tripod delayed by ``shift`` substeps at substep times
    k dt (k may exceed n: the angle keeps growing by 2 pi per period), and its speed over the
    substep ending there, [(k - 1) dt, k dt]: the clock switches phase on substep boundaries, so
    the substep ending at a switch still has the old phase's speed (sampling the speed at the
    end would apply the new phase's torque one substep early, an O(dt) shift of the switch)."""
    t_s, t_c = n_stance * dt, n * dt
    slow = gait.sweep / t_s
    fast = (TWO_PI - gait.sweep) / (t_c - t_s)
    revs, kk = np.divmod(k + n - shift, n)
    tau = kk * dt
    in_stance = kk < n_stance
    ang = np.where(in_stance, slow * tau, gait.sweep + fast * (tau - t_s))
    ang = ang + gait.offset - 0.5 * gait.sweep + TWO_PI * (revs - 1)
    if shift:  # the second tripod is half a revolution ahead at the reset
        ang = ang + TWO_PI
    return ang, np.where((kk - 1) % n < n_stance, slow, fast)


@dataclass(frozen=True)
class ClockArrays:
    """The reference of both tripods over one stride (no clock drift: the clock is an integer
    substep counter, docs/design_notes.md, pitfalls).

    Substep i integrates [i dt, (i + 1) dt] with forces evaluated at the end of it, so
    ``angle[i, j]`` (wrapped to [-pi, pi)) is leg j's reference angle at t = (i + 1) dt and
    ``speed[i, j]`` its reference speed over the substep (the clock switches phase on substep
    boundaries, so this is one phase's rate); both (n_substeps, 2). For traces:
    ``sample_ref`` (n_samples + 1, 2), the continuous reference at the sample times
    t_k = k T, k = 0 .. n_samples (the last is the next clock reset; ``sample_angle`` is
    the same, per leg: (2, n_samples + 1)), and ``phase`` (n_samples,) the clock phase at t_k.
    """

    n_substeps: int
    angle: np.ndarray
    speed: np.ndarray
    sample_ref: np.ndarray
    phase: np.ndarray

    @property
    def sample_angle(self) -> np.ndarray:
        """``sample_ref`` per leg, (2, n_samples + 1) [rad]."""
        return self.sample_ref.T


def clock_arrays(gait: Gait, dt: float, substeps_per_sample: int = 1) -> ClockArrays:
    """Tabulate the Buehler clock for both tripods over one stride, as arrays.

    The stride is rounded to a whole number of trace samples (and so of substeps), the stance
    to whole substeps; each rounding is below one sample period.
    """
    every = substeps_per_sample
    n = max(2 * every, 2 * every * round(gait.period / dt / (2 * every)))
    n_stance = min(n - 1, max(1, round(gait.stance_time / dt)))
    k = np.arange(0, n + 1)  # substep ends 1 .. n, and the reset k = 0 for the samples
    angles, speeds, samples = [], [], []
    for shift in (0, n // 2):
        ang, spd = _reference(k, n, n_stance, dt, gait, shift)  # element by element
        angles.append((ang[1:] + math.pi) % TWO_PI - math.pi)
        speeds.append(spd[1:])
        samples.append(ang[::every])  # the sample times k = 0, every, ..., n
    return ClockArrays(n, np.stack(angles, axis=1), np.stack(speeds, axis=1),
                       np.stack(samples, axis=1), k[:-1:every] / n)
