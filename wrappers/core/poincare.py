"""Steady-state detection on the Poincare section at the clock reset (paper Section II-B1).

The Poincare sample is estimated from the stride's own trace, so that it works on noisy logs:
over the last ``window`` samples before the reset, the mean hip-angle error of each leg [rad]
and the mean hip-speed error [rad/s] (the encoder difference across the window). It is close
to, but not the same as, the env's ``info["poincare"]`` (exact angle errors at the reset):
both converge to a fixed point on a limit cycle.

Beyond the paper, ``max_period`` > 1 also accepts limit cycles of period n <= max_period
(fixed points of the n-th return map, d_n = ||p_i - p_(i-n)|| inside the ball): on penetrable
ground some gaits settle into period-2 or period-3 cycles (alternating footprints), which
Eq. 3 with n = 1 never calls steady. The default, 1, is the paper's test.

The steady-state threshold on d (Eq. 3) is ``max(base, z * d_noise)``: ``base`` = 0.01 as in
the paper, and d_noise the standard deviation of d that sensor noise alone would produce,
computed from the noise level estimated in each stride's trace (``estimate_sensor_noise``). So
the threshold is the paper's on clean data and rises with the noise floor instead of declaring
every noisy stride a transient.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .markers import sample_period, stride_errors

DEFAULT_WINDOW = 20  # samples (20 ms at 1 kHz)
DEFAULT_BASE_THRESHOLD = 0.01  # paper Section IV-B
DEFAULT_Z = 4.0  # noise-floor multiple


def poincare_from_trace(stride: Mapping[str, np.ndarray], window: int = DEFAULT_WINDOW
                        ) -> np.ndarray:
    """(e_1, e_2, de_1, de_2): mean angle and speed errors over the last ``window`` samples."""
    return poincare_from_errors(stride_errors(stride), window)


def poincare_from_errors(errors: np.ndarray, window: int = DEFAULT_WINDOW) -> np.ndarray:
    """``poincare_from_trace`` on the (n, 4) error array of ``markers.stride_errors``."""
    w = min(window, len(errors))
    return np.add.reduce(errors[-w:], axis=0) / w


def poincare_from_errors_batch(errors: np.ndarray, window: int = DEFAULT_WINDOW) -> np.ndarray:
    """``poincare_from_errors`` of each stride of errors (n, c, M), bit for bit: (M, c). The
    window's samples are added one by one, in order, as numpy reduces the rows of one stride."""
    w = min(window, len(errors))
    total = errors[-w] + 0.0  # numpy's reduction starts from +0.0 (a -0.0 sum too)
    for j in range(1 - w, 0):
        total += errors[j]
    return (total / w).T


def estimate_sensor_noise(stride: Mapping[str, np.ndarray]) -> float:
    """Robust estimate of the per-sample hip-angle noise [rad] from the trace itself.

    The third difference of a smooth signal is small; of white noise it has variance 20 sigma^2.
    The median absolute value (scaled by 1.4826 for a Gaussian) ignores the few samples at
    touchdown and lift-off where the true signal is not smooth.
    """
    return noise_from_errors(stride_errors(stride))


def noise_from_errors(errors: np.ndarray) -> float:
    """``estimate_sensor_noise`` on the (n, 4) error array (angle columns 0-1)."""
    n = len(errors)
    if n < 4:
        raise ValueError(f"noise_from_errors: a third difference needs at least 4 samples, got "
                         f"{n}")
    # the legs' angle errors end to end, f = (e_1(0..n-1), e_2(0..n-1)), and their third
    # difference |f[3:] - 3 f[2:-1] + 3 f[1:-2] - f[:-3]| in that order: each numpy call is
    # one contiguous loop. The 3 differences that straddle two legs are set to NaN, which
    # partition sorts after every number, so the element at index legs * (n - 3) // 2 is the
    # one it is among the legs' own differences (NaN when half of those are NaN).
    legs = min(2, errors.shape[1])
    f = np.ascontiguousarray(errors[:, :legs].T).ravel()
    f3 = np.multiply(f, 3.0)
    d3 = np.subtract(f[3:], f3[2:-1])
    d3 += f3[1:-2]
    d3 -= f[:-3]
    flat = np.abs(d3, out=d3)
    for leg in range(1, legs):
        flat[leg * n - 3:leg * n] = math.nan
    half = legs * (n - 3) // 2
    flat.partition(half)
    return float(1.4826 * flat[half] / math.sqrt(20.0))


def noise_from_errors_batch(errors: np.ndarray) -> np.ndarray:
    """``noise_from_errors`` of each stride of errors (n, c, M), bit for bit: (M,). The third
    differences run down the samples of every leg and stride at once; each stride's median is
    then the element at index legs (n - 3) // 2 of its legs' differences, as there."""
    n, c, m = errors.shape
    if n < 4:
        raise ValueError(f"noise_from_errors: a third difference needs at least 4 samples, got "
                         f"{n}")
    legs = min(2, c)
    f = errors[:, :legs]
    f3 = np.multiply(f, 3.0)
    d3 = np.subtract(f[3:], f3[2:-1])
    d3 += f3[1:-2]
    d3 -= f[:-3]
    flat = np.abs(d3, out=d3).transpose(2, 1, 0).reshape(m, legs * (n - 3))
    half = legs * (n - 3) // 2
    flat.partition(half, axis=1)
    return 1.4826 * flat[:, half] / math.sqrt(20.0)


def _median(values) -> float:
    """``statistics.median``, the same arithmetic without its overhead."""
    data = sorted(values)
    n = len(data)
    if n % 2:
        return data[n // 2]
    return (data[n // 2 - 1] + data[n // 2]) / 2


def noise_floor_of_d(sigma: float, window: int, period: float) -> float:
    """Standard deviation of d = ||p_i - p_(i-1)|| caused by angle noise sigma alone.

    Per leg, the window mean of the angle error has variance sigma^2 / w and the window speed
    (an encoder difference across the window) variance 2 sigma^2 / (w T)^2; the difference of
    two independent samples doubles each.
    """
    var_angle = sigma ** 2 / window
    var_speed = 2.0 * sigma ** 2 / (window * period) ** 2
    return math.sqrt(2.0 * 2.0 * (var_angle + var_speed))


@dataclass
class SteadyState:
    d: float  # Eq. 3 distance to the previous Poincare sample (inf for the first stride)
    threshold: float
    steady: bool  # d inside the ball
    disturbance: bool  # abrupt rise of d out of the ball
    sigma: float  # noise estimate used for the threshold [rad]
    period: int = 1  # the smallest n with d_n inside the ball; 0 when not steady


class SteadyDetector:
    """Feeds on one Poincare sample per stride; tells steady strides from transients."""

    def __init__(self, base_threshold: float = DEFAULT_BASE_THRESHOLD, z: float = DEFAULT_Z,
                 window: int = DEFAULT_WINDOW, noise_memory: int = 15, max_period: int = 1):
        for name, value in (("base_threshold", base_threshold), ("z", z)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"SteadyDetector: {name} must be a positive number, got {value!r}")
        if window < 1:
            raise ValueError(f"SteadyDetector: window must be >= 1, got {window!r}")
        if isinstance(max_period, bool) or not isinstance(max_period, int) or max_period < 1:
            raise ValueError(f"SteadyDetector: max_period must be an int >= 1, got {max_period!r}")
        self.base_threshold, self.z, self.window = base_threshold, z, window
        self.max_period = max_period
        self._sigmas: deque[float] = deque(maxlen=noise_memory)
        self.reset()

    def reset(self) -> None:
        self._previous: deque[np.ndarray] = deque(maxlen=self.max_period)  # newest last
        self._was_steady = False
        self._sigmas.clear()

    def update(self, stride: Mapping[str, np.ndarray], errors: np.ndarray | None = None,
               period_s: float | None = None, sample: np.ndarray | None = None,
               sigma: float | None = None) -> SteadyState:
        """One stride; ``errors`` (n, 4), the sampling period [s], the Poincare sample
        (``poincare_from_errors``) and the noise estimate [rad] (``noise_from_errors``) may be
        passed when already computed."""
        errors = stride_errors(stride) if errors is None and (sample is None or sigma is None) \
            else errors
        period_s = sample_period(stride) if period_s is None else period_s
        p = poincare_from_errors(errors, self.window) if sample is None else sample
        self._sigmas.append(noise_from_errors(errors) if sigma is None else sigma)
        sigma = float(_median(self._sigmas))
        threshold = max(self.base_threshold,
                        self.z * noise_floor_of_d(sigma, self.window, period_s))
        # d_n = ||p_i - p_(i-n)|| for n = 1 .. max_period (as far back as this walk goes);
        # sqrt(v . v) is what np.linalg.norm computes for a vector, without its overhead
        dn = [math.sqrt(v.dot(v)) for v in (p - q for q in reversed(self._previous))]
        self._previous.append(p)
        d = dn[0] if dn else math.inf
        period = 0
        for n, dist in enumerate(dn, 1):
            if dist < threshold:
                period = n
                break
        steady = period > 0
        disturbance = self._was_steady and not steady
        self._was_steady = steady
        return SteadyState(d, threshold, steady, disturbance, sigma, period)
