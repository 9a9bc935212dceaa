"""A joint log cut into strides, and each stride's marker (paper Eq. 8, for any robot).

Stride boundaries, by what the log has:

1. a ``phase`` channel (the clock's phase in cycles): a stride starts where it passes an
   integer, the time interpolated between the two samples around it;
2. else a gait period [s] (given, or ``estimate_period`` from the signal): strides are
   windows of one period from the log's start, and each marker is read from the trajectory's
   own phase, where the fundamental (first Fourier harmonic) of the alignment channel peaks
   (``fundamental_peak``), wrapping round the window (on a limit cycle any period holds every
   phase once; so a log of two periods gives two strides). Without a clock, the marker is
   thus taken from the joint trajectory itself over one stride; the phase lag between clock
   and legs (which depends on the ground) is lost, the stride's shape and the channels'
   relative phases are kept.

The marker of a stride is the channels' periodic part (``periodic_part``: the error against
the reference where the log has one) at K equal phase bins: bin means when the stride has at
least two samples in every bin (footnote 5's box filter), else linear interpolation at the bin
centres (logs of 10 Hz and up have few samples per stride). ``derivatives=True`` appends each
channel's time derivative, as Eq. 8 pairs angles with speeds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .io import JointLog, LogError

DEFAULT_LOG_K = 32  # marker bins per stride for logs (a 20 Hz log of a 1.6 s gait has 32)
MIN_SAMPLES_PER_STRIDE = 4  # below this a stride's shape is not resolved
REFINE_HARMONICS = 4  # harmonics of the period fit (``refine_period``)
REFINE_SPAN = 0.05  # the fit searches +-5% around the autocorrelation's period


@dataclass
class LogStrides:
    """The complete strides of one log."""

    starts: np.ndarray  # (S + 1,) boundary times [s]: stride i is [starts[i], starts[i+1]]
    markers: np.ndarray  # (S, K, C') markers
    period: float  # the gait period [s] used (median stride duration)
    period_source: str  # "phase", "given" or "estimated"
    labels: list[str | None]  # each stride's ground from the row labels (None: mixed or none)
    gaits: list[tuple | None]  # each stride's clock (gait columns), None without them

    def __len__(self) -> int:
        return len(self.markers)


def rotating(x: np.ndarray) -> bool:
    """A joint that turns round and round (RHex's legs), logged as an angle wrapped into one
    turn [rad]: its values span at most 2 pi, it jumps by more than pi somewhere, and once
    unwrapped it has turned more than one revolution."""
    if np.ptp(x) > 2 * np.pi * 1.01 or not np.any(np.abs(np.diff(x)) > np.pi):
        return False
    return bool(abs(np.unwrap(x)[-1] - np.unwrap(x)[0]) > 2 * np.pi)


def periodic_part(log: JointLog, period: float | None = None) -> np.ndarray:
    """(n, C) what the markers are made of: each channel's error against its reference (Eq.
    8) where the log has one; else the channel, and for a rotating joint (``rotating``) its
    unwrapped angle minus a clock of constant speed, which stands in for the missing
    reference: the best straight line in time, or, with the gait ``period`` [s] known, the
    whole number of turns per period that line rounds to (so that a log's length and phase do
    not tilt it)."""
    x = log.errors().copy()
    for c in range(x.shape[1]):
        if (log.refs is None or np.isnan(log.refs[:, c]).all()) and rotating(x[:, c]):
            u = np.unwrap(x[:, c])
            slope = np.polyfit(log.t, u, 1)[0]
            if period is not None:
                slope = 2 * np.pi * round(slope * period / (2 * np.pi)) / period
            ramp = slope * log.t
            x[:, c] = u - ramp - np.mean(u - ramp)
    return x


def detrend(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """x minus its best straight line in t, per channel: a drift (or what is left of a
    rotating joint's turning) leaks into every frequency of a period fit."""
    a = np.stack([t - t.mean(), np.ones_like(t)], axis=1)
    return x - a @ np.linalg.lstsq(a, x, rcond=None)[0]


def standardise(x: np.ndarray) -> np.ndarray:
    """Zero mean, unit standard deviation per channel (constant channels left at zero)."""
    x = x - x.mean(axis=0)
    s = x.std(axis=0)
    return x / np.where(s > 0, s, 1.0)


def uniform(t: np.ndarray, x: np.ndarray) -> tuple[float, np.ndarray]:
    """(dt, x on a uniform grid of dt = the median sample step), by linear interpolation."""
    dt = float(np.median(np.diff(t)))
    grid = t[0] + dt * np.arange(int((t[-1] - t[0]) / dt) + 1)
    return dt, np.stack([np.interp(grid, t, x[:, c]) for c in range(x.shape[1])], axis=1)


def estimate_period(log: JointLog, min_period: float | None = None,
                    max_period: float | None = None) -> float:
    """The gait period [s] from the autocorrelation of the standardised channels, summed over
    channels (unbiased: divided by the overlap at each lag): the first peak within 80% of the
    highest, refined by a parabola through it and its neighbours. Lags up to 2/3 of the log,
    so that a log of two strides and a bit is enough."""
    x = detrend(log.t, periodic_part(log))
    dt, x = uniform(log.t, x)
    z = standardise(x)
    n = len(z)
    spec = np.fft.rfft(z, 2 * n, axis=0)
    acf = np.fft.irfft((spec * spec.conj()).real, axis=0)[:n].sum(axis=1)
    acf = acf / (n - np.arange(n))
    if acf[0] <= 0:
        raise LogError(f"{log.source}: every channel is constant; no period to estimate")
    acf = acf / acf[0]
    lo = max(2, int(np.ceil((min_period or 0.0) / dt)))
    hi = min(int(2 * n / 3), n - 2, int((max_period or np.inf) / dt) if max_period else n)
    peaks = [i for i in range(max(lo, 1), hi) if acf[i] > 0 and acf[i] >= acf[i - 1]
             and acf[i] > acf[i + 1]]
    if not peaks:
        raise LogError(f"{log.source}: no periodic structure found between lags of {lo * dt:g} "
                       f"and {hi * dt:g} s; give the gait period (period=..., --period)")
    top = max(acf[i] for i in peaks)
    i = next(i for i in peaks if acf[i] >= 0.8 * top)
    a, b, c = acf[i - 1], acf[i], acf[i + 1]
    shift = 0.5 * (a - c) / (a - 2 * b + c) if a - 2 * b + c != 0 else 0.0
    return refine_period(log.t, detrend(log.t, periodic_part(log)), float((i + shift) * dt))


def harmonic_power(t: np.ndarray, z: np.ndarray, periods: np.ndarray) -> np.ndarray:
    """For each T in ``periods``: the variance of z (n, C) that a Fourier series of period T
    (harmonics 1..REFINE_HARMONICS and a constant) explains, by least squares, summed over
    channels: how well one period explains the whole log. A least-squares fit, unlike a
    periodogram peak, is not pulled off by a log that is not a whole number of periods."""
    tt = t - t[0]
    out = np.empty(len(periods))
    for i, period in enumerate(periods):
        w = 2 * np.pi * np.arange(1, REFINE_HARMONICS + 1) / period
        a = np.concatenate([np.ones((len(tt), 1)), np.cos(np.outer(tt, w)),
                            np.sin(np.outer(tt, w))], axis=1)
        q, _ = np.linalg.qr(a)
        out[i] = float(np.sum((q.T @ z) ** 2))
    return out


def refine_period(t: np.ndarray, x: np.ndarray, period: float) -> float:
    """The period within REFINE_SPAN of ``period`` [s] that maximises ``harmonic_power``: the
    autocorrelation peak is good to a few percent, and an error of e per stride shifts the
    stride starts by e more every stride; the harmonic fit uses every sample of the log."""
    z = standardise(x)
    grid = period * (1.0 + np.linspace(-REFINE_SPAN, REFINE_SPAN, 201))
    power = harmonic_power(t, z, grid)
    i = int(np.clip(np.argmax(power), 1, len(grid) - 2))
    fine = np.linspace(grid[i - 1], grid[i + 1], 41)
    return float(fine[int(np.argmax(harmonic_power(t, z, fine)))])


def phase_starts(log: JointLog) -> np.ndarray:
    """Times [s] where the clock phase passes an integer (phase in cycles, wrapping or not)."""
    ph = log.phase
    steps = np.diff(ph)
    wraps = steps < -0.5  # a wrap from ~1 to ~0
    unwrapped = np.concatenate([[ph[0]], ph[0] + np.cumsum(steps + wraps)])
    cycle = np.floor(unwrapped)
    idx = np.flatnonzero(np.diff(cycle) > 0) + 1  # first sample of a new cycle
    starts = []
    for i in idx:
        target = cycle[i]
        if unwrapped[i] == target:
            starts.append(log.t[i])
        else:
            f = (target - unwrapped[i - 1]) / (unwrapped[i] - unwrapped[i - 1])
            starts.append(log.t[i - 1] + f * (log.t[i] - log.t[i - 1]))
    if unwrapped[0] == cycle[0]:
        starts.insert(0, log.t[0])
    return np.array(starts)


def fundamental_peak(log: JointLog, period: float, channel: int = 0) -> float:
    """A time [s] where the fundamental of ``channel``'s periodic part peaks:
    x(t) ~ c cos(w t) + s sin(w t) = R cos(w t - atan2(s, c)) peaks at atan2(s, c) / w."""
    if not 0 <= channel < log.channels.shape[1]:
        raise LogError(f"{log.source}: align channel {channel} is not one of its "
                       f"{log.channels.shape[1]} channels")
    x = detrend(log.t, periodic_part(log, period)[:, [channel]])[:, 0]
    w = 2 * np.pi / period
    a = np.stack([np.cos(w * log.t), np.sin(w * log.t), np.ones_like(log.t)], axis=1)
    c, s, _ = np.linalg.lstsq(a, x, rcond=None)[0]
    return float(np.arctan2(s, c) / w)


def window_marker(t: np.ndarray, x: np.ndarray, start: float, end: float, ref: float,
                  k: int) -> np.ndarray:
    """(k, C) marker of the stride [start, end]: bin j holds phase (j + 1/2) / k after ``ref``
    (mod one stride), so a window that does not start at ``ref`` wraps round."""
    period = end - start
    inside = (t >= start) & (t < end)
    if inside.sum() >= 2 * k:
        bins = np.minimum((((t[inside] - ref) / period) % 1.0 * k).astype(int), k - 1)
        counts = np.bincount(bins, minlength=k)
        if counts.min() > 0:
            sums = np.zeros((k, x.shape[1]))
            np.add.at(sums, bins, x[inside])
            return sums / counts[:, None]
    tau = ref + (np.arange(k) + 0.5) / k * period
    tau = start + (tau - start) % period
    return np.stack([np.interp(tau, t, x[:, c]) for c in range(x.shape[1])], axis=1)


def _stride_values(values: np.ndarray | None, t: np.ndarray, start: float, end: float):
    if values is None:
        return None
    inside = (t >= start) & (t < end)
    got = values[inside]
    if len(got) == 0:
        return None
    if got.ndim == 1:  # labels: the stride's ground only if all its rows agree
        return str(got[0]) if np.all(got == got[0]) else None
    return tuple(float(v) for v in got[0]) if np.all(got == got[0]) else None


def log_strides(log: JointLog, k: int = DEFAULT_LOG_K, period: float | None = None,
                derivatives: bool = False, align_channel: int = 0) -> LogStrides:
    """The log's complete strides and their markers (module docstring)."""
    if k < 2:
        raise LogError(f"{log.source}: k (marker bins) must be >= 2, got {k}")
    period = period if period is not None else log.period
    if period is not None and not period > 0:
        raise LogError(f"{log.source}: period must be a positive number of seconds, got "
                       f"{period!r}")
    if log.phase is not None:
        starts, source = phase_starts(log), "phase"
        starts = starts[(starts >= log.t[0]) & (starts <= log.t[-1])]
    else:
        source = "given" if period is not None else "estimated"
        period = period if period is not None else estimate_period(log)
        whole = int(np.floor((log.t[-1] - log.t[0]) / period * (1 + 1e-12)))
        starts = log.t[0] + period * np.arange(whole + 1)
    if len(starts) < 2:
        raise LogError(f"{log.source}: not one complete stride in "
                       f"{log.t[-1] - log.t[0]:g} s of log")
    per_stride = np.diff(starts) * log.rate
    if np.median(per_stride) < MIN_SAMPLES_PER_STRIDE:
        raise LogError(f"{log.source}: {np.median(per_stride):.1f} samples per stride at "
                       f"{log.rate:g} Hz; at least {MIN_SAMPLES_PER_STRIDE} are needed")
    x = periodic_part(log, float(np.median(np.diff(starts))))
    ref = None if log.phase is not None else fundamental_peak(log, period, align_channel)
    if derivatives:
        x = np.concatenate([x, np.gradient(x, log.t, axis=0)], axis=1)
    markers = np.stack([window_marker(log.t, x, a, b, a if ref is None else ref, k)
                        for a, b in zip(starts[:-1], starts[1:], strict=True)])
    bounds = list(zip(starts[:-1], starts[1:], strict=True))
    return LogStrides(starts, markers, float(np.median(np.diff(starts))), source,
                      [_stride_values(log.row_labels, log.t, a, b) for a, b in bounds],
                      [_stride_values(log.gait, log.t, a, b) for a, b in bounds])
