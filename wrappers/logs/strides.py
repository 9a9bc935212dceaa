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
least 2 K samples and every bin one (footnote 5's box filter), else linear interpolation at
the bin centres (logs of 10 Hz and up have few samples per stride). ``derivatives=True``
appends each channel's time derivative, as Eq. 8 pairs angles with speeds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .io import JointLog, LogError

DEFAULT_LOG_K = 32  # marker bins per stride for logs (a 20 Hz log of a 1.6 s gait has 32)
MIN_SAMPLES_PER_STRIDE = 4  # below this a stride's shape is not resolved
REFINE_HARMONICS = 4  # harmonics of the period fit (``refine_period``)
REFINE_SPAN = 0.05  # the fit searches +-5% around the autocorrelation's period
BLOCKS_PER_PERIOD = 64  # samples per period the fit needs (block means of denser logs)
MAX_ACF_SAMPLES = 1 << 16  # longer logs are block-averaged for the autocorrelation
SUBHARMONIC_GAIN = 0.5  # twice the period wins when it halves the unexplained variance


class PeriodError(LogError):
    """The gait period of a log cannot be found from its signal."""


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


def turns_unit(x: np.ndarray) -> float | None:
    """If ``x`` is a joint that turns round and round (RHex's legs): the angle of one turn of
    its wrapped log (2 pi or 360: it spans at most one turn and jumps by more than half a turn
    somewhere), or 0.0 for an unwrapped log (it drifts by more than two turns, much more than
    it wobbles about its trend); it must have turned more than one revolution. Else None."""
    for turn in (2 * np.pi, 360.0):
        if np.ptp(x) <= turn * 1.01 and np.any(np.abs(np.diff(x)) > turn / 2):
            u = np.unwrap(x, period=turn)
            return turn if abs(u[-1] - u[0]) > turn else None
    drift = abs(x[-1] - x[0])
    if drift > 2 * 2 * np.pi:
        i = np.arange(len(x), dtype=np.float64)
        if np.std(x - np.polyval(np.polyfit(i, x, 1), i)) < 0.1 * drift:
            return 0.0
    return None


def rotating(x: np.ndarray) -> bool:
    """``turns_unit`` found a turning joint."""
    return turns_unit(x) is not None


def periodic_part(log: JointLog, period: float | None = None) -> np.ndarray:
    """(n, C) what the markers are made of: each channel's error against its reference (Eq.
    8) where the log has one; else the channel, and for a rotating joint (``turns_unit``) its
    unwrapped angle minus a clock of constant speed, which stands in for the missing
    reference: the best straight line in time, or, for a wrapped log with the gait ``period``
    [s] known, the whole number of turns per period that line rounds to (so that a log's length
    and phase do not tilt it)."""
    x = log.errors().copy()
    mark = (x.shape, float(x[0].sum()), float(x[-1].sum()))  # the channels it was found for
    kept = log.meta.get("_turns")  # what turns_unit found of each channel, kept on the log
    if kept is None or kept[0] != mark:
        kept = log.meta["_turns"] = (mark, [
            None if log.refs is not None and not np.isnan(log.refs[:, c]).all()
            else turns_unit(x[:, c]) for c in range(x.shape[1])])
    turns = kept[1]
    for c, turn in enumerate(turns):
        if turn is not None:
            u = np.unwrap(x[:, c], period=turn) if turn else x[:, c]
            slope = np.polyfit(log.t, u, 1)[0]
            if period is not None and turn:
                slope = turn * round(slope * period / turn) / period
            elif period is not None:  # unwrapped, unit unknown: the line fitted with the cycle
                w = 2 * np.pi * np.arange(1, REFINE_HARMONICS + 1) / period
                a = np.concatenate([np.ones((len(log.t), 1)), log.t[:, None],
                                    np.cos(np.outer(log.t, w)), np.sin(np.outer(log.t, w))], 1)
                slope = np.linalg.lstsq(a, u, rcond=None)[0][1]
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


def block_means(t: np.ndarray, x: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """(t, x) averaged over blocks of ``step`` [s] when the samples are closer than that: a
    1 kHz log is fitted as fast as a 64-samples-per-stride one, and noise is averaged, not
    aliased."""
    dt = float(np.median(np.diff(t)))
    f = int(step // dt)
    if f < 2:
        return t, x
    n = len(t) // f * f
    return t[:n].reshape(-1, f).mean(axis=1), x[:n].reshape(-1, f, x.shape[1]).mean(axis=1)


def estimate_period(log: JointLog, min_period: float | None = None,
                    max_period: float | None = None) -> float:
    """The gait period [s] from the signal. The autocorrelation of the standardised channels,
    summed over channels (unbiased: divided by the overlap at each lag), is searched for peaks
    after its first fall below zero (so that noise at short lags is not a period), up to 2/3 of
    the log (so that two strides and a bit are enough): the first peak within 80% of the
    highest. A peak at twice that lag wins when a Fourier series of that period explains the
    log much better (``SUBHARMONIC_GAIN``: a strong second harmonic, as a knee has, puts an
    autocorrelation peak at half the period). ``refine_period`` then fits it."""
    xt = detrend(log.t, periodic_part(log))
    dt, x = uniform(log.t, xt)
    if len(x) > MAX_ACF_SAMPLES:  # block means: the autocorrelation only needs the shape
        f = -(-len(x) // MAX_ACF_SAMPLES)
        x = x[:len(x) // f * f].reshape(-1, f, x.shape[1]).mean(axis=1)
        dt *= f
    z = standardise(x)
    n = len(z)
    spec = np.fft.rfft(z, 2 * n, axis=0)
    acf = np.fft.irfft((spec * spec.conj()).real, axis=0)[:n].sum(axis=1)
    acf = acf / (n - np.arange(n))
    if acf[0] <= 0:
        raise PeriodError(f"{log.source}: every channel is constant; no period to estimate")
    acf = acf / acf[0]
    below = np.flatnonzero(acf < 0)
    lo = max(2, int(below[0]) if len(below) else 2, int(np.ceil((min_period or 0.0) / dt)))
    hi = min(int(2 * n / 3), n - 2, int(max_period / dt) if max_period else n)
    peaks = [i for i in range(lo, hi) if acf[i] > 0 and acf[i] >= acf[i - 1]
             and acf[i] > acf[i + 1]]
    if not peaks:
        raise PeriodError(f"{log.source}: no periodic structure found between lags of {lo * dt:g} "
                       f"and {hi * dt:g} s; give the gait period (period=..., --period)")
    top = max(acf[i] for i in peaks)
    i = next(i for i in peaks if acf[i] >= 0.8 * top)
    a, b, c = acf[i - 1], acf[i], acf[i + 1]
    shift = 0.5 * (a - c) / (a - 2 * b + c) if a - 2 * b + c != 0 else 0.0
    period = float((i + shift) * dt)
    period = refine_period(log.t, xt, period)
    if 2 * period < (log.t[-1] - log.t[0]) * 2 / 3:  # room for two strides of twice that
        tb, xb = block_means(log.t, xt, period / BLOCKS_PER_PERIOD)
        zb = standardise(xb)
        one = harmonic_power_chunked(tb, zb, np.array([period]), REFINE_HARMONICS)[0]
        two = harmonic_power_chunked(tb, zb, np.array([2 * period]), 2 * REFINE_HARMONICS)[0]
        total = float(np.sum(zb ** 2))
        if total - two < (1 - SUBHARMONIC_GAIN) * (total - one):
            period = refine_period(log.t, xt, 2 * period)
    return period


def harmonic_power(t: np.ndarray, z: np.ndarray, periods: np.ndarray,
                   harmonics: int = REFINE_HARMONICS) -> np.ndarray:
    """For each T in ``periods``: the variance of z (n, C) that a Fourier series of period T
    (``harmonics`` harmonics and a constant) explains, by least squares (normal equations,
    all periods at once), summed over channels: how well one period explains the whole log.
    A least-squares fit, unlike a periodogram peak, is not pulled off by a log that is not a
    whole number of periods."""
    tt = t - t[0]
    w = 2 * np.pi * np.arange(1, harmonics + 1)[None, :] / np.asarray(periods)[:, None]
    arg = w[:, None, :] * tt[None, :, None]  # (G, n, H)
    a = np.concatenate([np.ones((len(w), len(tt), 1)), np.cos(arg), np.sin(arg)], axis=2)
    at = a.transpose(0, 2, 1)
    ata, atz = at @ a, at @ z
    coef = np.linalg.pinv(ata, hermitian=True) @ atz  # lstsq's minimum-norm solution
    return (coef * atz).sum(axis=(1, 2))


HARMONIC_CHUNK = 4_000_000  # design-matrix entries per chunk of periods (32 MB)


def harmonic_power_chunked(t: np.ndarray, z: np.ndarray, periods: np.ndarray,
                           harmonics: int = REFINE_HARMONICS) -> np.ndarray:
    """``harmonic_power`` over chunks of the periods, so that a long log's design matrices
    stay within ``HARMONIC_CHUNK`` entries."""
    per = max(1, HARMONIC_CHUNK // (len(t) * (2 * harmonics + 1)))
    return np.concatenate([harmonic_power(t, z, periods[i:i + per], harmonics)
                           for i in range(0, len(periods), per)])


def refine_period(t: np.ndarray, x: np.ndarray, period: float) -> float:
    """The period within REFINE_SPAN of ``period`` [s] that maximises ``harmonic_power``: the
    autocorrelation peak is good to a few percent, and an error of e per stride shifts the
    stride starts by e more every stride; the harmonic fit uses every stride of the log
    (block means of BLOCKS_PER_PERIOD per period). Three grids of 21, each spanning two steps
    of the last about its best, then the vertex of a parabola through the best three."""
    t, x = block_means(t, x, period / BLOCKS_PER_PERIOD)
    z = standardise(x)
    lo, hi = period * (1.0 - REFINE_SPAN), period * (1.0 + REFINE_SPAN)
    for _ in range(3):
        grid = np.linspace(lo, hi, 21)
        power = harmonic_power_chunked(t, z, grid)
        i = int(np.clip(np.argmax(power), 1, len(grid) - 2))
        lo, hi = grid[i - 1], grid[i + 1]
    a, b, c = power[i - 1], power[i], power[i + 1]
    curve = a - 2 * b + c
    shift = float(np.clip(0.5 * (a - c) / curve, -1.0, 1.0)) if curve < 0 else 0.0
    return float(grid[i] + shift * (grid[1] - grid[0]))


def phase_starts(log: JointLog) -> np.ndarray:
    """Times [s] where the clock phase passes an integer (phase in cycles, wrapping or not).
    A crossing counts only once the phase has moved half a cycle on from the last one, so
    that a noisy phase near an integer does not start strides of a few samples."""
    ph = log.phase
    steps = np.diff(ph)
    if np.any(steps < -0.5) and np.ptp(ph) > 1.5:
        raise LogError(f"{log.source}: the phase wraps but spans {np.ptp(ph):.3g}; in cycles a "
                       "wrapping phase stays in [0, 1): give its unit (phase_unit='rad' or "
                       "'deg', --phase-unit)")
    steps = steps - np.round(steps)  # a wrap either way (noise about 0 and 1) is no progress
    unwrapped = np.concatenate([[ph[0]], ph[0] + np.cumsum(steps)])
    starts, armed, last = [], True, unwrapped[0]
    if unwrapped[0] == np.floor(unwrapped[0]):
        starts.append(log.t[0])
        armed = False
    for i in range(1, len(unwrapped)):
        if not armed and unwrapped[i] - last >= 0.5:
            armed = True
        target = np.floor(unwrapped[i])
        if armed and unwrapped[i - 1] < target <= unwrapped[i]:
            f = (target - unwrapped[i - 1]) / (unwrapped[i] - unwrapped[i - 1])
            starts.append(log.t[i - 1] + f * (log.t[i] - log.t[i - 1]))
            armed, last = False, target
    return np.array(starts)


def fundamental_peak(log: JointLog, period: float, channel: int = 0) -> float:
    """A time [s] where the fundamental of ``channel``'s periodic part peaks:
    x(t) ~ c cos(w t) + s sin(w t) = R cos(w t - atan2(s, c)) peaks at atan2(s, c) / w."""
    if not 0 <= channel < log.channels.shape[1]:
        raise LogError(f"{log.source}: align channel {channel} is not one of its "
                       f"{log.channels.shape[1]} channels")
    raw = periodic_part(log, period)[:, [channel]]
    x = detrend(log.t, raw)[:, 0]
    w = 2 * np.pi / period
    a = np.stack([np.cos(w * log.t), np.sin(w * log.t), np.ones_like(log.t)], axis=1)
    c, s, _ = np.linalg.lstsq(a, x, rcond=None)[0]
    scale = float(np.std(raw))
    if scale == 0 or not math.hypot(c, s) > 1e-6 * scale:
        raise LogError(f"{log.source}: align channel {log.names[channel]!r} has no fundamental "
                       "to align strides by; choose another (align_channel=, --align-channel)")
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
    late = (tau > t[-1]) & (tau - period >= t[0])  # a last window a sample short: one period
    tau[late] -= period  # earlier, the same phase
    return np.stack([np.interp(tau, t, x[:, c]) for c in range(x.shape[1])], axis=1)


def _stride_values(values: np.ndarray | None, t: np.ndarray, start: float, end: float):
    if values is None:
        return None
    inside = (t >= start) & (t < end)
    got = values[inside]
    if len(got) == 0:
        return None
    if got.ndim == 1:  # labels: the stride's ground only if all its rows agree (not empty)
        return str(got[0]) if np.all(got == got[0]) and got[0] != "" else None
    return tuple(float(v) for v in got[0]) if np.all(got == got[0]) else None


MIXED_RATE = 1.5  # a log whose 10th and 90th percentile sample steps differ more is refused
AUTO = "auto"  # align_channel=: from the log's start when the logs start with their clock
START_CONCENTRATION = 0.5  # the least mean resultant length of the logs' start phases
START_P = 1e-3  # ... and the most Rayleigh p-value (a uniform start phase rejected)


def start_phase(log: JointLog, period: float, channel: int = 0) -> float:
    """Where in its cycle (0 .. 1) the log starts, read from ``channel``'s fundamental."""
    return float(((fundamental_peak(log, period, channel) - log.t[0]) / period) % 1.0)


def rayleigh_p(phases: np.ndarray) -> float:
    """The Rayleigh test's p-value that phases (cycles) are uniform on the circle (Zar,
    Biostatistical Analysis, 4th ed., 1999, Eq. 27.4)."""
    n = len(phases)
    r_n = n * abs(np.mean(np.exp(2j * np.pi * np.asarray(phases))))
    return float(math.exp(math.sqrt(1 + 4 * n + 4 * (n * n - r_n * r_n)) - (1 + 2 * n)))


def shared_start(phases: list[float]) -> tuple[bool, float]:
    """(do the logs start at one phase of their clock, the mean resultant length R): R at
    least ``START_CONCENTRATION`` and the Rayleigh test rejecting a uniform start phase at
    ``START_P``. A CPG started with each log gives R near 1 (the development set's runs:
    0.9999); logs cut from a walk at random give R near 1 / sqrt(N)."""
    if len(phases) < 2:
        return False, math.nan
    r = float(abs(np.mean(np.exp(2j * np.pi * np.asarray(phases)))))
    return (r >= START_CONCENTRATION and rayleigh_p(np.asarray(phases)) < START_P), r


def resolve_align(logs: list[JointLog], periods: list[float | None]) -> tuple[int | None, float]:
    """``align_channel="auto"`` for these logs (each with its period; None: a phase channel,
    or none found): None (from each log's start) when they start together (``shared_start``
    on the first channel), else 0; and the concentration R."""
    phases = []
    for log, period in zip(logs, periods, strict=True):
        if period is not None and log.phase is None:
            try:
                phases.append(start_phase(log, period))
            except (LogError, ValueError, ArithmeticError, np.linalg.LinAlgError):
                pass  # the log fails where it is cut, with its reason
    together, r = shared_start(phases)
    return (None if together else 0), r


def check_sampling(log: JointLog) -> None:
    """A log that can be cut: not every channel constant, and one sampling rate (strides,
    bins and the noise estimate assume it; jitter and a few dropped rows are fine)."""
    if np.all(np.ptp(log.channels, axis=0) == 0):
        raise LogError(f"{log.source}: every channel is constant: no gait in it")
    dt = np.diff(log.t)
    lo, hi = np.percentile(dt, [10, 90])
    if hi > MIXED_RATE * lo:
        raise LogError(f"{log.source}: mixed sampling rates (sample steps from {lo:.4g} to "
                       f"{hi:.4g} s); resample the log to one rate")


def log_strides(log: JointLog, k: int = DEFAULT_LOG_K, period: float | None = None,
                derivatives: bool = False, align_channel: int | None = 0) -> LogStrides:
    """The log's complete strides and their markers (module docstring). ``align_channel``
    None: without a phase channel, every log starts at its clock's phase 0 (a CPG started
    with the log), so markers keep the lag between the clock and the legs."""
    if k < 2:
        raise LogError(f"{log.source}: k (marker bins) must be >= 2, got {k}")
    check_sampling(log)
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
        dt = float(np.median(np.diff(log.t)))  # the last sample stands for one step
        whole = int(np.floor((log.t[-1] - log.t[0] + dt) / period * (1 + 1e-12)))
        starts = log.t[0] + period * np.arange(whole + 1)
    if len(starts) < 2:
        raise LogError(f"{log.source}: not one complete stride in "
                       f"{log.t[-1] - log.t[0]:g} s of log")
    per_stride = np.diff(starts) * log.rate
    if np.median(per_stride) < MIN_SAMPLES_PER_STRIDE:
        raise LogError(f"{log.source}: {np.median(per_stride):.1f} samples per stride at "
                       f"{log.rate:g} Hz; at least {MIN_SAMPLES_PER_STRIDE} are needed")
    x = periodic_part(log, float(np.median(np.diff(starts))))
    if log.phase is not None:
        ref = None
    elif align_channel is None:  # the log starts at the clock's phase 0
        ref = float(log.t[0])
    else:
        ref = fundamental_peak(log, period, align_channel)
    if derivatives:
        x = np.concatenate([x, np.gradient(x, log.t, axis=0)], axis=1)
    markers = np.stack([window_marker(log.t, x, a, b, a if ref is None else ref, k)
                        for a, b in zip(starts[:-1], starts[1:], strict=True)])
    bounds = list(zip(starts[:-1], starts[1:], strict=True))
    return LogStrides(starts, markers, float(np.median(np.diff(starts))), source,
                      [_stride_values(log.row_labels, log.t, a, b) for a, b in bounds],
                      [_stride_values(log.gait, log.t, a, b) for a, b in bounds])
