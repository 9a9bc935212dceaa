"""A data set of logs: each log cut into strides once (``stride_logs``), with the logs that
cannot be used listed with a reason instead of stopping the rest, and cross-validation by
log (``cross_validate``).

A log whose own period cannot be found from its signal (``PeriodError``), or does not cut
it, gets the data set's consensus period, the median of the periods estimated for the other
logs, and says so (``period_source`` "consensus"). ``strict=True`` stops at the first log
that fails.
"""

from __future__ import annotations

import math
import numbers
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .classify import build_table, classify_log, ground_of, strides_of
from .failures import FAILURE_KINDS, LogFailure, failure  # noqa: F401
from .io import JointLog, LogError
from .log_table import DEFAULT_MATCHER
from .strides import (
    AUTO,
    DEFAULT_LOG_K,
    PeriodError,
    check_sampling,
    estimate_period,
    resolve_align,
)

# What a log that cannot be used raises: a LogError that says why, or, on a log no check
# foresaw, anything else (listed with its type, so that no log is lost without a reason).
USE_ERRORS = (Exception,)


# The kind of a failure, from words of its message (the first that matches).
@dataclass
class StridedLogs:
    """``stride_logs``' answer: the usable logs, each one's period and its source."""

    logs: list[JointLog]
    periods: dict[int, float | None]  # id(log) -> the period to stride it with [s]
    sources: dict[int, str]  # id(log) -> "phase", "given", "header", "estimated", "consensus"
    consensus: float | None  # the median estimated period [s]
    failures: list[LogFailure]
    align_channel: int | None = 0  # as resolved ("auto": None when the logs start together)
    start_concentration: float = math.nan  # R of the logs' start phases (``shared_start``)


CONSENSUS = "consensus"  # period=: every log without a phase channel takes the consensus
ONE_CLOCK_SPREAD = 0.02  # the estimated periods' interquartile range / median of one clock
PERIOD_SAMPLE = 256  # logs whose periods are estimated first, to find one clock


def one_clock(periods: list[float], start_together: bool) -> bool:
    """The logs run one open-loop clock: they start at one phase of it (``shared_start``)
    and their estimated periods agree (interquartile range within ``ONE_CLOCK_SPREAD`` of
    the median). Each log's own estimate is then worse than their median: a short log from
    rest holds a start-up transient that pulls its estimate, and one period for every log
    phases every marker alike."""
    if not start_together or len(periods) < 8:
        return False
    q1, med, q3 = np.percentile(periods, [25, 50, 75])
    return bool(q3 - q1 <= ONE_CLOCK_SPREAD * med)


def check_settings(logs: list[JointLog], k: int, period, align_channel) -> None:
    """Settings that would fail every log, refused once, up front."""
    if isinstance(k, bool) or not isinstance(k, numbers.Integral) or k < 2:
        raise LogError(f"k (marker bins) must be a whole number >= 2, got {k!r}")
    if isinstance(period, str) and period != CONSENSUS:
        raise LogError(f"period must be a number of seconds, None or {CONSENSUS!r}, got "
                       f"{period!r}")
    if isinstance(period, numbers.Real) and not (math.isfinite(period) and period > 0):
        raise LogError(f"period must be a positive number of seconds, got {period!r}")
    if isinstance(align_channel, numbers.Integral) and logs:
        c = min(log.channels.shape[1] for log in logs)
        if not 0 <= align_channel < c:
            raise LogError(f"align channel {align_channel} is not one of the logs' channels "
                           f"(0 to {c - 1})")


def majority_channels(logs: list[JointLog]) -> tuple[str, ...] | None:
    """The channel names most logs have (a table needs one set)."""
    if not logs:
        return None
    return Counter(log.names for log in logs).most_common(1)[0][0]


def stride_logs(logs: list[JointLog], k: int = DEFAULT_LOG_K,
                period: float | str | None = None, derivatives: bool = False,
                align_channel: int | str | None = AUTO, cache: dict | None = None,
                strict: bool = False, labelled: bool = False,
                progress: Callable[[int, int], None] | None = None,
                fallback_period: float | None = None) -> StridedLogs:
    """Cut every log (module docstring). ``period``: [s] for every log; None: each log's own
    (phase channel, header, or estimated; the consensus where none is found); "consensus":
    the consensus for every log without a phase channel or a header period (one open-loop
    clock for the whole data set, whose period each short log estimates less well than all
    of them together). ``align_channel``: a channel, None (from each log's start), or "auto"
    (the default): from each log's start when the logs without a phase channel start at one
    phase of their clock (``strides.shared_start`` on the first channel), else the first
    channel. With "auto" and no ``period``, logs that run one clock (``one_clock``, judged
    on the periods of up to ``PERIOD_SAMPLE`` logs spread over the set, estimated first)
    all take the consensus period (``period_source`` "consensus"); the others estimate
    theirs.
    Logs whose channels are not the majority's are left out (a table takes one set), and,
    with ``labelled``, logs without a ground. A log whose own period fails to cut is tried
    with the consensus. ``cache``: ``classify.strides_of``'s; ``progress``: called with (logs
    done, logs) as it goes (estimating periods, then cutting strides). ``strict``: the first
    log that fails stops it, a log without a period of its own included. ``fallback_period``:
    the consensus [s] to use when these logs give none (a table's, for a log classified
    alone)."""
    check_settings(logs, k, period, align_channel)
    cache = {} if cache is None else cache
    names = majority_channels(logs)
    periods: dict[int, float | None] = {}
    sources: dict[int, str] = {}
    failures: list[LogFailure] = []
    n = len(logs)

    def lose(log: JointLog, e: Exception) -> None:
        if strict:
            raise e
        periods.pop(id(log), None)
        sources.pop(id(log), None)
        failures.append(failure(e, log.source))

    def retry_with(log: JointLog, consensus: float | None) -> bool:
        """Its own period did not cut it: the data set's may."""
        if sources[id(log)] != "estimated" or consensus is None or strict:
            return False
        try:
            strides_of(log, k, consensus, derivatives, align_channel, cache)
        except USE_ERRORS:
            return False
        periods[id(log)], sources[id(log)] = consensus, CONSENSUS
        return True

    pending = []
    shared = None  # the consensus of one clock, once the sampled logs show one
    own: dict[int, float] = {}  # the sampled logs' own periods (kept for them)
    need = [g for g in logs if g.phase is None and g.period is None and g.names == names]
    if period is None and align_channel == AUTO and not strict and len(need) >= 8:
        pick = need[::max(1, len(need) // PERIOD_SAMPLE)][:PERIOD_SAMPLE]
        for g in pick:
            try:
                own[id(g)] = estimate_period(g)
            except USE_ERRORS:
                pass
        if own:
            known = [g for g in pick if id(g) in own]
            found, r = resolve_align(known, [own[id(g)] for g in known])
            if one_clock(list(own.values()), found is None):
                shared = float(np.median(list(own.values())))
                align_channel, start_r = None, r
    for i, log in enumerate(logs):
        try:
            if log.names != names:
                raise LogError(f"{log.source}: channels {list(log.names)}, not the other logs' "
                               f"{list(names)}: the table's channels are one set")
            if labelled:
                ground_of(log)
            check_sampling(log)
            if log.phase is not None:
                periods[id(log)], sources[id(log)] = None, "phase"
            elif isinstance(period, numbers.Real):
                periods[id(log)], sources[id(log)] = float(period), "given"
            elif log.period is not None:
                periods[id(log)], sources[id(log)] = log.period, "header"
            elif shared is not None:
                periods[id(log)], sources[id(log)] = shared, CONSENSUS
            elif id(log) in own:
                periods[id(log)], sources[id(log)] = own[id(log)], "estimated"
            else:
                try:
                    periods[id(log)], sources[id(log)] = estimate_period(log), "estimated"
                except PeriodError as e:
                    if strict:
                        raise
                    pending.append((log, e))
        except USE_ERRORS as e:
            lose(log, e)
        if progress is not None:
            progress(i + 1, 2 * n)
    estimated = [periods[id(g)] for g in logs if sources.get(id(g)) == "estimated"]
    consensus = shared if shared is not None else \
        float(np.median(estimated)) if estimated else fallback_period
    for log, e in pending:
        if consensus is None:
            reason = failure(e, log.source).reason.split("; give the gait period")[0]
            failures.append(LogFailure(log.source, f"{reason}, and no other log's period to "
                                                   "take (give --period)"))
        else:
            periods[id(log)], sources[id(log)] = consensus, CONSENSUS
    if period == CONSENSUS:
        for log in logs:
            if sources.get(id(log)) == "estimated" and id(log) in periods:
                periods[id(log)], sources[id(log)] = consensus, CONSENSUS
    concentration = math.nan if shared is None else start_r
    if align_channel == AUTO:
        known = [g for g in logs if id(g) in periods]
        align_channel, concentration = resolve_align(known, [periods[id(g)] for g in known])
    for i, log in enumerate(logs):
        if id(log) in periods:
            try:
                strides_of(log, k, periods[id(log)], derivatives, align_channel, cache)
            except USE_ERRORS as e:
                if not retry_with(log, consensus):
                    lose(log, e)
        if progress is not None:
            progress(n + i + 1, 2 * n)
    usable = [g for g in logs if id(g) in periods]
    return StridedLogs(usable, periods, sources, consensus, failures, align_channel,
                       concentration)


def ground_of_source(source: str) -> str:
    """The ground folder a lost log sat in (``logs/<ground>/<log>``), for counting it."""
    parts = source.replace("\\", "/").split("/")
    if len(parts) < 2 or not parts[-2]:
        raise LogError(f"{source}: no ground folder")
    return parts[-2]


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
                   baseline: float | None = None, **table_args) -> dict:
    """Accuracy per log and per stride, each fold's table built without its test logs.
    ``table_args`` go to ``build_table``; ``failures``: logs already lost (when read), listed
    with the rest; ``progress(stage, done, total)``; ``baseline``: a window [s] for the
    raw-window net (``baseline.cross_validate_windows``) on the same folds."""
    cache: dict = {}
    k = table_args.get("k", DEFAULT_LOG_K)
    args = {key: table_args.get(key, default) for key, default in
            (("period", None), ("derivatives", False), ("align_channel", AUTO))}
    cut = stride_logs(logs, k, cache=cache, strict=strict, labelled=True,
                      progress=None if progress is None else
                      (lambda d, n: progress("strides", d, n)), **args)
    lost = list(failures or []) + cut.failures
    usable = cut.logs
    if not usable:
        raise LogError("cross-validation: no usable log (" + "; ".join(
            f"{f.source}: {f.reason}" for f in lost[:3]) + ")")
    assignment = folds_by_log(usable, folds, seed)
    table_args = {key: v for key, v in table_args.items() if key != "period"}
    table_args["align_channel"] = cut.align_channel
    rows, stride_right, stride_n, all_right, all_n, tables = [], 0, 0, 0, 0, []
    for f, test in enumerate(assignment):
        held = set(test)
        train = [usable[i] for i in range(len(usable)) if i not in held]
        table = build_table(train, **table_args, cache=cache, periods=cut.periods, seed=seed)
        tables.append(table.fit_info())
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
    base = None
    if baseline is not None:
        from .baseline import cross_validate_windows

        base = cross_validate_windows(usable, assignment, baseline, seed)
    grounds = sorted({r["truth"] for r in rows} | {r["label"] for r in rows})
    confusion = {t: {p: sum(r["truth"] == t and r["label"] == p for r in rows) for p in grounds}
                 for t in grounds}
    right = sum(r["right"] for r in rows)
    lost_by = Counter()
    for x in lost:
        try:
            lost_by[ground_of_source(x.source)] += 1
        except LogError:
            pass
    per_ground = {}
    for g in grounds:
        mine = [r for r in rows if r["truth"] == g]
        if mine or lost_by[g]:
            hit = sum(r["right"] for r in mine)
            per_ground[g] = {"logs": len(mine), "right": hit, "lost": lost_by[g],
                             "accuracy": hit / len(mine) if mine else None,
                             "accuracy_counting_lost": hit / (len(mine) + lost_by[g])}
    chosen = Counter(t.get("chosen", t["matcher"]) for t in tables)
    return {"logs": len(rows), "folds": len(assignment),
            "matcher": table_args.get("matcher", DEFAULT_MATCHER), "chosen": dict(chosen),
            "n_positions": [t.get("n_positions", 0) for t in tables],
            "per_ground": per_ground,
            "per_log_accuracy": right / len(rows),
            "per_log_accuracy_counting_lost": right / (len(rows) + len(lost)),
            "per_stride_accuracy": stride_right / stride_n if stride_n else None,
            "steady_strides": stride_n,
            "per_stride_accuracy_all": all_right / all_n if all_n else None, "strides": all_n,
            "lost": len(lost),
            "failures": [x.as_dict() for x in lost],
            "consensus_period": cut.consensus,
            "align_channel": "start" if cut.align_channel is None else cut.align_channel,
            "start_concentration": None if math.isnan(cut.start_concentration) else
            cut.start_concentration,
            "period_sources": {s: sum(r["period_source"] == s for r in rows)
                               for s in sorted({r["period_source"] for r in rows})},
            "baseline": base, "tables": tables, "confusion": confusion, "rows": rows,
            "fold_logs": [[usable[i].source for i in f] for f in assignment]}
