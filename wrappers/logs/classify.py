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
walks, ``experiments/offline_logs.py``, ``results/offline_logs.json``).

The per-log label is the table's label of the log's mean steady marker (of all its strides
when none is steady), with the fraction of steady strides whose own label agrees.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from ..poincare import DEFAULT_Z
from .io import JointLog, LogError
from .log_table import LogTable
from .strides import DEFAULT_LOG_K, REFINE_HARMONICS, LogStrides, log_strides, periodic_part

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
    agreement: float  # fraction of the steady strides labelled log_label (nan: none steady)
    period: float  # [s]
    period_source: str
    truth: list[str | None] | None = None  # per-stride ground from the log's own labels

    def as_dict(self) -> dict:
        out = dict(self.__dict__)
        out["d"] = [None if not math.isfinite(v) else v for v in self.d]
        out["agreement"] = None if math.isnan(self.agreement) else self.agreement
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


def strides_of(log: JointLog, k: int, period: float | None, derivatives: bool,
               align_channel: int, cache: dict | None = None
               ) -> tuple[LogStrides, np.ndarray, np.ndarray, float]:
    """``log_strides`` and ``steady_flags`` of a log; ``cache`` (a dict) keeps them per log
    and settings, for a cross-validation that strides every log once."""
    key = (id(log), k, period, derivatives, align_channel)
    if cache is not None and key in cache:
        return cache[key]
    st = log_strides(log, k, period, derivatives, align_channel)
    out = (st, *steady_flags(log, st))
    if cache is not None:
        cache[key] = out
    return out


def classify_log(log: JointLog, table: LogTable, period: float | None = None,
                 cache: dict | None = None) -> LogLabels:
    """Per-stride labels, steady flags and the per-log label of one log against ``table``."""
    table.check_log(log.names, log.source)
    st, d, steady, threshold = strides_of(log, table.k, period, table.derivatives,
                                          table.align_channel, cache)
    scores = [table.scores(m) for m in st.markers]
    labels = [table.labels[int(np.argmin(s))] for s in scores]
    use = steady if steady.any() else np.ones(len(st), bool)
    log_scores = table.scores(st.markers[use].mean(axis=0))
    log_label = table.labels[int(np.argmin(log_scores))]
    agree = [lab == log_label for lab, s in zip(labels, steady, strict=True) if s]
    truth = [lab or log.label for lab in st.labels] if (log.row_labels is not None or log.label)\
        else None
    return LogLabels(log.source, [float(v) for v in st.starts], labels,
                     [bool(v) for v in steady], [float(v) for v in d], threshold,
                     [table.margin(s) for s in scores], log_label, table.margin(log_scores),
                     float(np.mean(agree)) if agree else math.nan, st.period,
                     st.period_source, truth)


def build_table(logs: list[JointLog], matcher: str = "template", k: int = DEFAULT_LOG_K,
                derivatives: bool = False, period: float | None = None,
                align_channel: int = 0, cache: dict | None = None) -> LogTable:
    """A table from labelled logs: each ground's entry is made of the steady strides of its
    logs (all of a log's strides when none is steady); strides whose rows carry two grounds
    are left out."""
    if not logs:
        raise LogError("build_table: no logs")
    names = logs[0].names
    by_label: dict[str, list[np.ndarray]] = {}
    for log in logs:
        if log.names != names:
            raise LogError(f"{log.source}: channels {list(log.names)} differ from "
                           f"{logs[0].source}'s {list(names)}")
        if log.label is None and log.row_labels is None:
            raise LogError(f"{log.source}: no ground label (a 'label' column, a '# label:' "
                           "header, or a folder named after the ground)")
        st, _, steady, _ = strides_of(log, k, period, derivatives, align_channel, cache)
        use = steady if steady.any() else np.ones(len(st), bool)
        for i in np.flatnonzero(use):
            ground = (st.labels[i] if log.row_labels is not None else None) or log.label
            if ground is not None:
                by_label.setdefault(ground, []).append(st.markers[i])
    labels = sorted(by_label)
    return LogTable(labels, [np.stack(by_label[g]) for g in labels], names, k, derivatives,
                    align_channel, matcher)


def folds_by_log(logs: list[JointLog], folds: int, seed: int = 0) -> list[list[int]]:
    """Test-log indices of each fold: every ground's logs shuffled and dealt round the folds,
    so that a log (all its strides) sits in exactly one fold."""
    if folds < 2:
        raise LogError(f"cross-validation needs folds >= 2, got {folds}")
    rng = np.random.default_rng(seed)
    out: list[list[int]] = [[] for _ in range(folds)]
    grounds: dict[str, list[int]] = {}
    for i, log in enumerate(logs):
        grounds.setdefault(ground_of(log), []).append(i)
    deal = 0
    for g in sorted(grounds):
        for i in rng.permutation(grounds[g]):
            out[deal % folds].append(int(i))
            deal += 1
    return [sorted(f) for f in out if f]


def ground_of(log: JointLog) -> str:
    """The log's ground: its label, else the most common of its row labels."""
    if log.label is not None:
        return log.label
    named = [v for v in (log.row_labels.tolist() if log.row_labels is not None else []) if v]
    if not named:
        raise LogError(f"{log.source}: no ground label")
    return Counter(named).most_common(1)[0][0]


def cross_validate(logs: list[JointLog], folds: int = 5, seed: int = 0, **table_args) -> dict:
    """Accuracy per log and per steady stride, each fold's table built without its test logs.
    ``table_args`` go to ``build_table``."""
    assignment = folds_by_log(logs, folds, seed)
    rows, stride_right, stride_n, cache = [], 0, 0, {}
    for f, test in enumerate(assignment):
        train = [logs[i] for i in range(len(logs)) if i not in set(test)]
        table = build_table(train, **table_args, cache=cache)
        for i in test:
            res = classify_log(logs[i], table, table_args.get("period"), cache)
            truth = ground_of(logs[i])
            rows.append({"log": logs[i].source, "fold": f, "truth": truth,
                         "label": res.log_label, "right": res.log_label == truth})
            for lab, s, t in zip(res.labels, res.steady, res.truth or [], strict=False):
                if s and t is not None:
                    stride_n += 1
                    stride_right += lab == t
    grounds = sorted({r["truth"] for r in rows} | {r["label"] for r in rows})
    confusion = {t: {p: sum(r["truth"] == t and r["label"] == p for r in rows) for p in grounds}
                 for t in grounds}
    return {"logs": len(rows), "folds": len(assignment),
            "per_log_accuracy": float(np.mean([r["right"] for r in rows])),
            "per_stride_accuracy": stride_right / stride_n if stride_n else None,
            "steady_strides": stride_n, "confusion": confusion, "rows": rows,
            "fold_logs": [[logs[i].source for i in f] for f in assignment]}
