"""Offline classification of joint logs: per-stride labels, steady flags and a per-log label;
tables built from labelled logs; cross-validation by log.

Steady strides (the paper's Eq. 3, for logs): a stride is steady when its marker repeats the
previous stride's. With every channel in units of its spread over the log (``s_c``), the
stride-to-stride change is d_i = RMS over bins and channels of (m_i - m_(i-1)) / s_c, and the
stride is steady when d_i^2 < STEADY_REL^2 + n^2 (1 + z sqrt(2 / (K C))): the noise-free ball,
STEADY_REL, in quadrature with what sensor noise alone adds, n^2 the mean squared difference
of two noisy bins (per-sample noise, ``_channel_noise``, divided by the samples in a bin),
plus z standard deviations of its mean over K C bins.

STEADY_REL = 0.02 is the best of 0.01, 0.02, 0.03, 0.05 and 0.1 on the env's own walks (hip
angles, their references and the phase channel): there the test agrees with the paper's
Eq. 3 detector (the wrapper's) on 99.3% of strides, and on 96.9-98.8% with the others (four
walks, ``experiments/studies/offline_logs.py``, ``results/offline_logs.json``).

Short logs that start from rest have few steady strides, or none, so every stride counts,
weighted by how near it is to steady (``stride_weights``): 1 inside the steady ball, and
(threshold / d)^2 beyond; a stride that a positional table matches by its index from the
log's start (``choose_positions``, ``log_table``) weighs 1. The per-log label is, for a
probabilistic table (every matcher but ``template``), the ground of the largest weighted sum
of the strides' log posteriors (a product of probabilities); for ``template``, the label of
the log's weighted mean marker. The agreement is the weighted share of strides whose own
label is the log's.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from ..core.poincare import DEFAULT_Z
from .io import JointLog, LogError
from .log_table import DEFAULT_MATCHER, LogTable
from .strides import (
    AUTO,
    DEFAULT_LOG_K,
    REFINE_HARMONICS,
    LogStrides,
    estimate_period,
    log_strides,
    periodic_part,
    resolve_align,
)

CONSENSUS_SOURCE = "consensus"  # a log given its table's one-clock period
STEADY_REL = 0.02  # noise-free RMS change of a steady stride, in units of the channel spread


@dataclass
class LogLabels:
    """The answer for one log."""

    source: str
    starts: list[float]  # stride boundaries [s]
    labels: list[str]  # per stride
    steady: list[bool]
    d: list[float]  # stride-to-stride change (inf for the first stride)
    threshold: float
    margins: list[float]
    log_label: str
    log_margin: float
    agreement: float  # weighted share of the strides labelled log_label
    period: float  # [s]
    period_source: str  # "phase", "given", "estimated" or "consensus"
    truth: list[str | None] | None = None  # per-stride ground from the log's own labels
    weights: list[float] | None = None  # each stride's weight in the log's label

    def as_dict(self) -> dict:
        out = dict(self.__dict__)
        out["d"] = [None if not math.isfinite(v) else v for v in self.d]
        out["agreement"] = None if math.isnan(self.agreement) else self.agreement
        out["segments"] = self.segments()
        return out

    def segments(self) -> list[dict]:
        """Runs of consecutive strides with the same label: ground, from and to [s], strides
        (a log that crosses several grounds gets one per ground it crossed); strides of
        weight 0 (a log's first) are left out."""
        return label_runs(self.labels, self.starts, self.weights)


def label_runs(labels: list[str], starts: list[float], weights: list[float] | None = None
               ) -> list[dict]:
    """Runs of consecutive strides with the same label (``LogLabels.segments``); strides of
    weight 0 left out when there are several."""
    out: list[dict] = []
    for i, lab in enumerate(labels):
        if weights is not None and weights[i] == 0 and len(labels) > 1:
            continue
        if out and out[-1]["ground"] == lab:
            out[-1]["to"], out[-1]["strides"] = starts[i + 1], out[-1]["strides"] + 1
        else:
            out.append({"ground": lab, "from": starts[i], "to": starts[i + 1], "strides": 1})
    return out


def _channel_noise(log: JointLog, period: float) -> np.ndarray:
    """Per-channel sample noise [channel units]: the smaller of two upper bounds, the third-
    difference estimate of ``poincare.noise_from_errors`` (which takes a curved signal for
    noise when a stride has few samples) and the residual of a Fourier series of the gait
    period fitted to the whole log (which takes transients and high harmonics for noise)."""
    e = periodic_part(log, period)
    d3 = np.abs(e[3:] - 3.0 * e[2:-1] + 3.0 * e[1:-2] - e[:-3])
    third = 1.4826 * np.median(d3, axis=0) / math.sqrt(20.0)
    h = max(1, min(REFINE_HARMONICS, int(period * log.rate - 1) // 2))
    tt = log.t - log.t[0]
    w = 2 * np.pi * np.arange(1, h + 1) / period
    a = np.concatenate([np.ones((len(tt), 1)), tt[:, None], np.cos(np.outer(tt, w)),
                        np.sin(np.outer(tt, w))], axis=1)
    resid = e - a @ np.linalg.lstsq(a, e, rcond=None)[0]
    dof = max(1, len(e) - a.shape[1])
    return np.minimum(third, np.sqrt((resid ** 2).sum(axis=0) / dof))


def steady_flags(log: JointLog, strides: LogStrides, z: float = DEFAULT_Z
                 ) -> tuple[np.ndarray, np.ndarray, float]:
    """(d (S,), steady (S,), threshold): the module's steady test."""
    m = strides.markers
    s = m.reshape(-1, m.shape[-1]).std(axis=0)
    s = np.where(s > 0, s, 1.0)
    d = np.full(len(m), math.inf)
    if len(m) > 1:
        diff = (m[1:] - m[:-1]) / s
        d[1:] = np.sqrt(np.mean(diff ** 2, axis=(1, 2)))
    per_bin = max(1.0, strides.period * log.rate / m.shape[1])
    noise = _channel_noise(log, strides.period)
    c = log.channels.shape[1]
    if m.shape[-1] > c:  # derivative channels: central differences over two samples
        noise = np.concatenate([noise, noise * log.rate / math.sqrt(2.0)])  # np.gradient
    n2 = float(np.mean(2.0 * noise ** 2 / per_bin / s ** 2))
    k_c = m.shape[1] * m.shape[2]
    threshold = math.sqrt(STEADY_REL ** 2 + n2 * (1.0 + z * math.sqrt(2.0 / k_c)))
    return d, d < threshold, threshold


def stride_weights(d: np.ndarray, threshold: float, n_positions: int = 0) -> np.ndarray:
    """(S,) each stride's weight in [0, 1] (module docstring): 1 inside the steady ball,
    (threshold / d)^2 beyond; 0 for the first stride, which has no previous one to show it
    near the limit cycle (a log from rest starts off it); all ones for a single stride. The
    first ``n_positions`` strides, which a positional table matches with a matcher of their
    own index from the log's start (``log_table``), weigh 1: that matcher has learned what a
    stride there looks like, transient or not, and its calibrated posterior says how sure."""
    d = np.asarray(d, dtype=np.float64)
    with np.errstate(divide="ignore"):
        w = np.where(d < threshold, 1.0, (threshold / d) ** 2)
    w[:n_positions] = 1.0
    return w if w.sum() > 0 else np.ones_like(w)


def strides_of(log: JointLog, k: int, period: float | None, derivatives: bool,
               align_channel: int | None, cache: dict | None = None
               ) -> tuple[LogStrides, np.ndarray, np.ndarray, float]:
    """``log_strides`` and ``steady_flags`` of a log; ``cache`` (a dict) keeps them per log
    and settings, for a cross-validation that strides every log once."""
    key = (id(log), k, period, derivatives, align_channel)
    if cache is not None and key in cache and cache[key][0] is log:  # not a freed log's id
        return cache[key][1]
    st = log_strides(log, k, period, derivatives, align_channel)
    out = (st, *steady_flags(log, st))
    if cache is not None:
        cache[key] = (log, out)
    return out


def classify_log(log: JointLog, table: LogTable, period: float | None = None,
                 cache: dict | None = None, period_source: str | None = None) -> LogLabels:
    """Per-stride labels, steady flags and the per-log label of one log against ``table``
    (``period_source``: what to report the period as, when the caller chose it). A log
    without a period of its own, against a table of logs of one clock (``one_clock``), takes
    the table's period."""
    table.check_log(log.names, log.source)
    if period is None and table.one_clock and log.phase is None and log.period is None:
        period, period_source = table.period, period_source or CONSENSUS_SOURCE
    st, d, steady, threshold = strides_of(log, table.k, period, table.derivatives,
                                          table.align_channel, cache)
    scores = table.scores_many(st.markers)
    labels = [table.labels[int(i)] for i in np.argmin(scores, axis=1)]
    w = stride_weights(d, threshold, table.n_positions)
    if table.probabilistic:
        log_scores = (w[:, None] * scores).sum(axis=0)
    else:
        log_scores = table.scores((w[:, None, None] * st.markers).sum(axis=0) / w.sum())
    log_label = table.labels[int(np.argmin(log_scores))]
    agree = float(np.sum(w * [lab == log_label for lab in labels]) / w.sum())
    truth = [lab or log.label for lab in st.labels] if (log.row_labels is not None or log.label)\
        else None
    return LogLabels(log.source, [float(v) for v in st.starts], labels,
                     [bool(v) for v in steady], [float(v) for v in d], threshold,
                     [table.margin(s) for s in scores], log_label, table.margin(log_scores),
                     agree, st.period, period_source or st.period_source, truth,
                     [float(v) for v in w])


def table_strides(log: JointLog, st: LogStrides, steady: np.ndarray, n_positions: int = 0
                  ) -> list[tuple[str, np.ndarray, int]]:
    """(ground, marker, index from the log's start) of the strides a table learns from: each
    of the first ``n_positions`` strides, and of the later ones the steady ones (every one
    when none is steady), less strides whose rows carry two grounds."""
    later = np.arange(len(st)) >= n_positions
    use = later & steady if (later & steady).any() else later.copy()
    use[:n_positions] = True
    out = []
    for i in np.flatnonzero(use):
        ground = (st.labels[i] if log.row_labels is not None else None) or log.label
        if ground is not None:
            out.append((ground, st.markers[i], int(i)))
    return out


MAX_POSITIONS = 6  # a positional table has at most this many strides from the start
POSITION_SHARE = 0.9  # ... each of which most logs (this share) have


def choose_positions(counts: list[int], align_channel: int | None, matcher: str,
                     phased: bool) -> int:
    """How many strides from a log's start get a matcher of their own (``log_table``): none
    for the template (the paper's method, alone), for logs with a phase channel, or for logs
    whose markers are not phased from their start (``align_channel`` not None: they do not
    start together, so a stride's index says nothing of where it is on the way to the limit
    cycle); none either for long logs (a median of more than ``MAX_POSITIONS`` strides: their
    steady strides carry the label). Else as many as ``POSITION_SHARE`` of the logs have."""
    if matcher == "template" or align_channel is not None or phased or not counts:
        return 0
    counts = np.asarray(counts)
    if np.median(counts) > MAX_POSITIONS:
        return 0
    p = 0
    while p < MAX_POSITIONS and np.mean(counts > p) >= POSITION_SHARE:
        p += 1
    return p


def build_table(logs: list[JointLog], matcher: str = DEFAULT_MATCHER, k: int = DEFAULT_LOG_K,
                derivatives: bool = False, period: float | None = None,
                align_channel: int | str | None = AUTO, cache: dict | None = None,
                periods: dict | None = None, n_positions: int | None = None,
                seed: int = 0) -> LogTable:
    """A table from labelled logs (``table_strides``). ``periods``: a period [s] per log
    (``id(log)``), as ``stride_logs`` chose them, else ``period`` for all; ``align_channel``
    "auto": as ``strides.resolve_align`` finds for these logs; ``n_positions``: strides from
    a log's start with a matcher of their own (None: ``choose_positions``); ``seed``: of the
    learned matchers."""
    if not logs:
        raise LogError("build_table: no logs")
    if isinstance(period, str):
        raise LogError(f"build_table: period must be a number of seconds or None, got "
                       f"{period!r} (a consensus period: crossval.stride_logs, then periods=)")
    if align_channel == AUTO:
        own = [(periods or {}).get(id(g), period) or g.period or
               (None if g.phase is not None else estimate_period(g)) for g in logs]
        align_channel, _ = resolve_align(logs, own)
    names = logs[0].names
    cut = []
    for log in logs:
        if log.names != names:
            raise LogError(f"{log.source}: channels {list(log.names)} differ from "
                           f"{logs[0].source}'s {list(names)}")
        if log.label is None and log.row_labels is None:
            raise LogError(f"{log.source}: no ground label (a 'label' column, a '# label:' "
                           "header, or a folder named after the ground)")
        p = periods.get(id(log), period) if periods is not None else period
        st, _, steady, _ = strides_of(log, k, p, derivatives, align_channel, cache)
        cut.append((st, steady))
    if n_positions is None:
        n_positions = choose_positions([len(st) for st, _ in cut], align_channel, matcher,
                                       any(g.phase is not None for g in logs))
    by_label: dict[str, list[np.ndarray]] = {}
    groups: dict[str, list[int]] = {}
    where: dict[str, list[int]] = {}
    for n, (log, (st, steady)) in enumerate(zip(logs, cut, strict=True)):
        for ground, marker, i in table_strides(log, st, steady, n_positions):
            by_label.setdefault(ground, []).append(marker)
            groups.setdefault(ground, []).append(n)
            where.setdefault(ground, []).append(i)
    if not by_label:
        raise LogError("build_table: no stride of any log carries a ground label")
    labels = sorted(by_label)
    if n_positions and not all(any(i >= n_positions for i in where[g]) for g in labels):
        # too few later strides for a pooled matcher of every ground: the last position's
        where = {g: [min(i, n_positions - 1) for i in where[g]] for g in labels}
    return LogTable(labels, [np.stack(by_label[g]) for g in labels], names, k, derivatives,
                    align_channel, matcher, [np.array(groups[g]) for g in labels],
                    positions=[np.array(where[g]) for g in labels], n_positions=n_positions,
                    seed=seed)


def ground_of(log: JointLog) -> str:
    """The log's ground: its label, else the most common of its row labels."""
    if log.label is not None:
        return log.label
    named = [v for v in (log.row_labels.tolist() if log.row_labels is not None else []) if v]
    if not named:
        raise LogError(f"{log.source}: no ground label")
    return Counter(named).most_common(1)[0][0]


