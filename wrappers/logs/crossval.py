"""A data set of logs: each log cut into strides once (``stride_logs``), with the logs that
cannot be used listed with a reason instead of stopping the rest, and cross-validation by
log (``cross_validate``).

A log whose own period cannot be found from its signal (``PeriodError``) gets the data
set's consensus period, the median of the periods estimated for the other logs, and says so
(``period_source`` "consensus"). ``strict=True`` stops at the first log that fails.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .classify import build_table, classify_log, ground_of, strides_of
from .io import JointLog, LogError
from .strides import DEFAULT_LOG_K, PeriodError, estimate_period

# What a log that cannot be used raises (LogError is a ValueError; numpy's linear algebra
# on a degenerate log, LinAlgError; overflow, ArithmeticError).
USE_ERRORS = (ValueError, ArithmeticError, np.linalg.LinAlgError)


@dataclass
class LogFailure:
    """A log left out, and why (one line)."""

    source: str
    reason: str

    def as_dict(self) -> dict:
        return {"log": self.source, "reason": self.reason}


def failure(e: Exception, source: str) -> LogFailure:
    """The failure of ``source``: the error's message without the file name it starts with."""
    msg = str(e)
    prefix = f"{source}: "
    return LogFailure(source, msg[len(prefix):] if msg.startswith(prefix) else msg)


@dataclass
class StridedLogs:
    """``stride_logs``' answer: the usable logs, each one's period and its source."""

    logs: list[JointLog]
    periods: dict[int, float | None]  # id(log) -> the period to stride it with [s]
    sources: dict[int, str]  # id(log) -> "phase", "given", "header", "estimated", "consensus"
    consensus: float | None  # the median estimated period [s]
    failures: list[LogFailure]


def stride_logs(logs: list[JointLog], k: int = DEFAULT_LOG_K, period: float | None = None,
                derivatives: bool = False, align_channel: int | None = 0,
                cache: dict | None = None, strict: bool = False,
                progress: Callable[[int, int], None] | None = None) -> StridedLogs:
    """Cut every log (module docstring). ``cache``: ``classify.strides_of``'s; ``progress``:
    called with (logs done, logs) as it goes."""
    cache = {} if cache is None else cache
    periods: dict[int, float | None] = {}
    sources: dict[int, str] = {}
    failures: list[LogFailure] = []
    pending: list[JointLog] = []
    n = len(logs)
    for i, log in enumerate(logs):
        try:
            if log.phase is not None:
                periods[id(log)], sources[id(log)] = None, "phase"
            elif period is not None or log.period is not None:
                periods[id(log)] = period if period is not None else log.period
                sources[id(log)] = "given" if period is not None else "header"
            else:
                try:
                    periods[id(log)], sources[id(log)] = estimate_period(log), "estimated"
                except PeriodError:
                    if strict:
                        raise
                    pending.append(log)
                    continue
            strides_of(log, k, periods[id(log)], derivatives, align_channel, cache)
        except USE_ERRORS as e:
            if strict:
                raise
            periods.pop(id(log), None)
            failures.append(failure(e, log.source))
        if progress is not None:
            progress(i + 1 - len(pending), n)
    estimated = [periods[id(g)] for g in logs if sources.get(id(g)) == "estimated"
                 and id(g) in periods]
    consensus = float(np.median(estimated)) if estimated else None
    for j, log in enumerate(pending):
        if consensus is None:
            failures.append(LogFailure(log.source, "no period of its own, and no other log's "
                                                   "to take (give --period)"))
        else:
            try:
                strides_of(log, k, consensus, derivatives, align_channel, cache)
                periods[id(log)], sources[id(log)] = consensus, "consensus"
            except USE_ERRORS as e:
                failures.append(failure(e, log.source))
        if progress is not None:
            progress(n - len(pending) + j + 1, n)
    usable = [g for g in logs if id(g) in periods]
    return StridedLogs(usable, periods, sources, consensus, failures)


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


def cross_validate(logs: list[JointLog], folds: int = 5, seed: int = 0, strict: bool = False,
                   failures: list[LogFailure] | None = None,
                   progress: Callable[[str, int, int], None] | None = None,
                   **table_args) -> dict:
    """Accuracy per log and per steady stride, each fold's table built without its test logs.
    ``table_args`` go to ``build_table``; ``failures``: logs already lost (when read), listed
    with the rest; ``progress(stage, done, total)``."""
    cache: dict = {}
    k = table_args.get("k", DEFAULT_LOG_K)
    args = {key: table_args.get(key, default) for key, default in
            (("period", None), ("derivatives", False), ("align_channel", 0))}
    cut = stride_logs(logs, k, cache=cache, strict=strict,
                      progress=None if progress is None else
                      (lambda d, n: progress("strides", d, n)), **args)
    lost = list(failures or []) + cut.failures
    usable = cut.logs
    if not usable:
        raise LogError("cross-validation: no usable log (" + "; ".join(
            f"{f.source}: {f.reason}" for f in lost[:3]) + ")")
    assignment = folds_by_log(usable, folds, seed)
    table_args = {key: v for key, v in table_args.items() if key != "period"}
    rows, stride_right, stride_n, all_right, all_n = [], 0, 0, 0, 0
    for f, test in enumerate(assignment):
        held = set(test)
        train = [usable[i] for i in range(len(usable)) if i not in held]
        table = build_table(train, **table_args, cache=cache, periods=cut.periods)
        for i in test:
            log = usable[i]
            res = classify_log(log, table, cut.periods[id(log)], cache, cut.sources[id(log)])
            truth = ground_of(log)
            rows.append({"log": log.source, "fold": f, "truth": truth, "label": res.log_label,
                         "right": res.log_label == truth, "period": res.period,
                         "period_source": res.period_source})
            for lab, s, t in zip(res.labels, res.steady, res.truth or [], strict=False):
                if t is not None:
                    all_n += 1
                    all_right += lab == t
                    stride_n += s
                    stride_right += s and lab == t
        if progress is not None:
            progress("folds", f + 1, len(assignment))
    grounds = sorted({r["truth"] for r in rows} | {r["label"] for r in rows})
    confusion = {t: {p: sum(r["truth"] == t and r["label"] == p for r in rows) for p in grounds}
                 for t in grounds}
    right = sum(r["right"] for r in rows)
    return {"logs": len(rows), "folds": len(assignment),
            "per_log_accuracy": right / len(rows),
            "per_log_accuracy_counting_lost": right / (len(rows) + len(lost)),
            "per_stride_accuracy": stride_right / stride_n if stride_n else None,
            "steady_strides": stride_n,
            "per_stride_accuracy_all": all_right / all_n if all_n else None, "strides": all_n,
            "lost": len(lost),
            "failures": [x.as_dict() for x in lost],
            "consensus_period": cut.consensus,
            "period_sources": {s: sum(r["period_source"] == s for r in rows)
                               for s in sorted({r["period_source"] for r in rows})},
            "confusion": confusion, "rows": rows,
            "fold_logs": [[usable[i].source for i in f] for f in assignment]}
