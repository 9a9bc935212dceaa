"""``rhex-logs``: classify the joint logs of a periodic legged robot (installed with the
package).

    rhex-logs build LOGS_OR_FOLDERS... --out TABLE.npz
        [--matcher auto|learned|logistic|mlp|template] [--k 32] [--derivatives] [--period S]
        [--align-channel auto|start|N] [--strict]
    rhex-logs classify LOG... --table TABLE [--period S] [--json OUT] [--plot OUT.png]
    rhex-logs crossval LOGS_OR_FOLDERS... [--folds 5] [--seed 0] [--matcher ...] [--json OUT]
        [--baseline] [--strict]

``build``: a table from labelled logs (a ``label`` column, a ``# label:`` header, or one
folder per ground). ``classify``: per-stride labels, steady flags and the per-log label, as
JSON and a plot; ``--table`` is a table made by ``build``, or, for the env's own logs
(``rhex-gym log-walk``), a marker table of the wrapper (a shipped name such as ``grounds``
or an ``.npz`` of ``rhex-gym build-table``). ``crossval``: accuracy per log and per stride,
cross-validated by log, and with ``--baseline`` raw-window models (logistic regression and
a small net) on the same folds. A log
that cannot be used is listed with its reason and the rest go on (``--strict``: stop at the
first). File format: ``wrappers/logs/io.py``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from ..core.table import TableError
from .baseline import DEFAULT_WINDOW
from .classify import build_table, classify_log, label_runs
from .crossval import CONSENSUS, LogFailure, cross_validate, failure, stride_logs
from .io import (
    LABEL,
    PHASE,
    PHASE_UNITS,
    TIME_NAMES,
    TIME_UNITS,
    LogError,
    LogFormat,
    _write_atomic,
    read_labelled_logs,
    read_log,
)
from .log_table import DEFAULT_MATCHER, LOG_MATCHERS, LogTable
from .strides import AUTO, DEFAULT_LOG_K


def check_output(path: Path, flag: str) -> None:
    """Refuse an output path that cannot be written, before the work: a folder, a path under
    a file, a folder that cannot be written to (tried with a temporary file). The error names
    the user's path. (``rhex_gym.results_io.check_writable`` does the same for the env's
    commands; the classifier's package cannot import it.)"""
    import tempfile

    path = Path(path)
    if path.is_dir():
        raise LogError(f"{flag} {str(path)!r} is a folder; give a file name")
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise LogError(f"{flag} {str(path)!r} cannot be written: {str(parent)!r} is a file, "
                       "not a folder")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=parent)
        os.close(fd)
        os.unlink(tmp)
    except OSError as e:
        raise LogError(f"{flag} {str(path)!r} cannot be written: {e.strerror or e}") from None


def seed_value(value: str) -> int:
    try:
        seed = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 0, got {value!r}") from None
    if seed < 0:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 0, got {seed}")
    return seed


def _positive(kind):
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
        return value
    return parse


def _format_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("reading another robot's CSV logs")
    g.add_argument("--time-column", default=None,
                   help=f"the time column (None: the first of {list(TIME_NAMES)} present)")
    g.add_argument("--time-unit", default="s", choices=sorted(TIME_UNITS), help="its unit")
    g.add_argument("--channels", nargs="+", default=None, metavar="NAME_OR_PATTERN",
                   help="the joint channels (names or patterns such as 'hip_*'; None: "
                        "every other numeric column)")
    g.add_argument("--phase-column", default=PHASE, help="the clock phase column, if any")
    g.add_argument("--phase-unit", default="cycles", choices=sorted(PHASE_UNITS),
                   help="its unit")
    g.add_argument("--label-column", default=LABEL, help="the ground label column, if any")


def _format(a: argparse.Namespace) -> LogFormat:
    return LogFormat(a.time_column, a.time_unit, tuple(a.channels) if a.channels else None,
                     a.phase_column, a.phase_unit, a.label_column)


def _marker_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--matcher", default=DEFAULT_MATCHER, choices=LOG_MATCHERS,
                   help="'template': the paper's Eq. 9 distance to each ground's mean "
                        "marker; 'learned': shrinkage LDA; 'logistic': logistic regression; "
                        "'mlp': a small net (both trained in torch); 'auto': whichever of "
                        "learned and logistic labels more of 20%% of the training logs held "
                        "out right. All but the template give calibrated probabilities")
    p.add_argument("--k", type=_at_least_two, default=DEFAULT_LOG_K, help="marker bins per "
                   "stride (>= 2)")
    p.add_argument("--derivatives", action="store_true",
                   help="append each channel's time derivative to the marker (Eq. 8's speeds)")
    p.add_argument("--period", type=_period, default=None, metavar="S|consensus",
                   help="gait period [s], or 'consensus': the median of the periods estimated "
                        "for every log, for all of them (one open-loop clock for the whole data "
                        "set). None: each log's phase channel, header, or its own estimate, "
                        "the consensus where none is found")
    p.add_argument("--align-channel", type=_align, default=AUTO, metavar="N|start|auto",
                   help="without a phase channel, markers are phased from channel N's peak "
                        "(from 0), or from each log's start ('start': every log starts at its "
                        "clock's phase 0, as a CPG started with the log), or 'auto': 'start' "
                        "when the logs' first channels show them starting at one phase of "
                        "their clock, else 0. With 'auto' and no --period, logs that start "
                        "together and whose estimated periods agree (one open-loop clock) all "
                        "take their median period, and the first strides from each log's "
                        "start get a matcher of their own")
    p.add_argument("--strict", action="store_true",
                   help="stop at the first log that cannot be used (else: list it, go on)")


def _at_least_two(text: str) -> int:
    value = _positive(int)(text)
    if value < 2:
        raise argparse.ArgumentTypeError(f"must be >= 2, got {value}")
    return value


def _period(text: str) -> float | str:
    return CONSENSUS if text == CONSENSUS else _positive(float)(text)


def _align(text: str) -> int | str | None:
    """'auto', 'start', or a channel number (a whole number >= 0)."""

    return {"start": None, AUTO: AUTO}[text] if text in ("start", AUTO) else seed_value(text)


def alignment(r: dict) -> str:
    """How a cross-validation phased its markers, in words."""
    if set(r["period_sources"]) == {"phase"}:
        return "the phase channel"
    conc = r.get("start_concentration")
    why = "" if conc is None else f", the logs' start phases concentrated at R = {conc:.2f}"
    return ("each log's start" if r["align_channel"] == "start" else
            f"channel {r['align_channel']}'s peak") + why


def _progress(stage: str, done: int, total: int) -> None:
    """A progress bar on a terminal's standard error (nothing when it is not a terminal)."""
    if not sys.stderr.isatty():
        return
    width = 30
    filled = width * done // max(1, total)
    end = "\n" if done >= total else ""
    print(f"\r{stage:8s} [{'#' * filled}{'.' * (width - filled)}] {done}/{total}", end=end,
          file=sys.stderr, flush=True)


def report_failures(failures: list[LogFailure], out=None) -> None:
    """One line per log left out, after a count by reason (on standard error)."""
    if not failures:
        return
    out = out or sys.stderr
    kinds: dict[str, int] = {}
    for f in failures:
        kinds[f.kind] = kinds.get(f.kind, 0) + 1
    print(f"rhex-logs: {len(failures)} logs left out (" + ", ".join(
        f"{n} {k}" for k, n in sorted(kinds.items())) + "):", file=out)
    for f in failures:
        print(f"  {f.source}: {f.reason}", file=out)


def write_json(path: Path, obj) -> None:
    _write_atomic(path, (json.dumps(obj, indent=1) + "\n").encode())


def load_table(spec: str):
    """A log table, or the wrapper's marker table (a shipped name or an .npz path)."""
    from ..core.table import SHIPPED_TABLES, MarkerTable, shipped_tables

    if spec in shipped_tables():
        return MarkerTable.load(SHIPPED_TABLES / f"{spec}.npz")
    if not Path(spec).is_file():
        raise LogError(f"--table: no file {spec!r}; a table of `rhex-logs build`, or a "
                       f"shipped marker table: {shipped_tables()}")
    try:
        return LogTable.load(spec)
    except LogError as e:
        log_error = e
    try:
        return MarkerTable.load(spec)
    except TableError as e:
        if "format_version" in str(e) or "made for another" in str(e):
            raise  # a marker table, of another format or for another robot: say so
        raise LogError(f"--table {spec}: not a table (neither a table of `rhex-logs build` "
                       f"nor a marker table of the wrapper: {_first_reason(log_error, spec)})"
                       ) from None


def _is_npz(path: str) -> bool:
    """The file is a zip archive (what ``np.savez`` writes)."""
    import zipfile

    return zipfile.is_zipfile(path)


def _first_reason(e: Exception, spec: str) -> str:
    """Why a file is not a log table, without its path and the numpy pickling advice."""
    if not _is_npz(spec):
        return "it is not an .npz archive"
    return str(e).replace(f"{spec}: ", "").split(" (")[0]


def classify_env_one(log, table) -> dict:
    """An env log (``rhex-gym log-walk``) against a marker table of the wrapper."""
    from ..core.table import MarkerTable
    from .env_logs import classify_env_log, is_env_log, missing_env_columns

    if not is_env_log(log):
        raise LogError(f"{log.source}: a marker table of the wrapper classifies the env's own "
                       f"logs (rhex-gym log-walk); this log lacks {missing_env_columns(log)}. "
                       "For another robot, build a table from its labelled logs with "
                       "`rhex-logs build`")
    assert isinstance(table, MarkerTable)
    labs = classify_env_log(log, table)
    names = {i: table.terrain_name(i) for i in table.terrain_ids}
    steady = [lab for lab in labs if lab.steady and lab.stride_label in names]
    votes = [names[lab.stride_label] for lab in steady]
    log_label = max(set(votes), key=votes.count) if votes else ""
    starts = np.concatenate([[0], np.flatnonzero(np.diff(log.phase) < 0) + 1])
    bounds = [float(log.t[i]) for i in starts] + [float(log.t[-1])]
    labels = [names.get(lab.stride_label, "") for lab in labs]
    truth = [str(log.row_labels[i]) or None for i in starts[:len(labels)]] \
        if log.row_labels is not None else None
    return {"source": log.source, "labels": labels, "starts": bounds[:len(labels) + 1],
            "truth": truth,
            "steady": [lab.steady for lab in labs], "log_label": log_label,
            "agreement": votes.count(log_label) / len(votes) if votes else None,
            "segments": label_runs(labels, bounds),
            "stiffness_estimate": [None if math.isnan(lab.estimate) else lab.estimate
                                   for lab in labs]}


def summary(path: str, r: dict) -> str:
    """One line per log: its label and agreement; for a log that crosses several grounds,
    the grounds it crossed instead, one line each (ground, from, to, strides)."""
    agree = r.get("agreement")
    steady = f"{sum(r['steady'])} of {len(r['steady'])} strides steady"
    segs = [sg for sg in r.get("segments", []) if sg["ground"]]
    runs = [sg for sg in segs if sg["strides"] >= MIN_SEGMENT_STRIDES]
    if len({sg["ground"] for sg in runs}) <= 1:  # one ground, and a stray stride or two
        return f"{path}: {r['log_label'] or '-'} ({steady}" + \
            ("" if agree is None else f", agreement {agree:.2f}") + ")"
    return f"{path}: {len({sg['ground'] for sg in runs})} grounds in {len(runs)} runs ({steady}):" \
        + "\n" + "\n".join(
            f"  {sg['ground']:>10s}  {sg['from']:8.2f} - {sg['to']:8.2f} s  {sg['strides']:4d} "
            "strides" for sg in runs) + (f"\n  ({len(segs) - len(runs)} shorter runs of under "
                                         f"{MIN_SEGMENT_STRIDES} strides not shown)"
                                         if len(runs) < len(segs) else "")


MIN_SEGMENT_STRIDES = 3  # runs of fewer strides are left out of the printed segments


def classify_paths(paths: list[str], table, period: float | None, fmt: LogFormat | None,
                   strict: bool) -> tuple[list[tuple[str, object, dict]], list[LogFailure]]:
    """(path, log, result) for each log that could be classified, and the failures."""
    failures: list[LogFailure] = []
    logs = []
    for path in paths:
        try:
            logs.append((path, read_log(path, fmt=fmt)))
        except Exception as e:  # noqa: BLE001 - listed with its reason, the rest go on
            if strict:
                raise
            failures.append(failure(e, path))
    out = []
    if isinstance(table, LogTable):
        if period is None and table.one_clock:  # the table's logs ran one clock: its period
            period = table.period
        cache: dict = {}
        cut = stride_logs([log for _, log in logs], table.k, period, table.derivatives,
                          table.align_channel, cache, strict=strict,
                          fallback_period=table.period)
        failures += cut.failures
        for path, log in logs:
            if id(log) in cut.periods:
                try:
                    res = classify_log(log, table, cut.periods[id(log)], cache,
                                       period_source=cut.sources[id(log)])
                    out.append((path, log, res.as_dict()))
                except Exception as e:  # noqa: BLE001
                    if strict:
                        raise
                    failures.append(failure(e, log.source))
        return out, failures
    for path, log in logs:
        try:
            out.append((path, log, classify_env_one(log, table)))
        except Exception as e:  # noqa: BLE001
            if strict:
                raise
            failures.append(failure(e, log.source))
    return out, failures


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="rhex-logs", description=" ".join(
        __doc__.split("\n\n")[0].replace("``", "").split()))
    sub = p.add_subparsers(dest="cmd", required=True)
    defaults = argparse.ArgumentDefaultsHelpFormatter  # every option's default in its help
    b = sub.add_parser("build", help="a table from labelled logs", formatter_class=defaults)
    b.add_argument("paths", nargs="+", help="log files, ground folders, or a folder of them")
    b.add_argument("--out", type=Path, required=True, help="the table (.npz)")
    b.add_argument("--json", type=Path, default=None,
                   help="write what was built and the logs left out here")
    _marker_args(b)
    _format_args(b)
    c = sub.add_parser("classify", help="per-stride and per-log labels of logs",
                       formatter_class=defaults)
    c.add_argument("logs", nargs="+", help=".csv or .npz logs")
    c.add_argument("--table", required=True, help="a table of `rhex-logs build`, or a marker "
                   "table of the wrapper for the env's own logs")
    c.add_argument("--period", type=_period, default=None, metavar="S|consensus",
                   help="gait period [s], or 'consensus' of the logs given (see crossval)")
    c.add_argument("--json", type=Path, default=None, help="write the results here")
    c.add_argument("--plot", type=Path, default=None,
                   help="a PNG per log (LOG's name appended when several logs): labels over "
                        "time against the truth, and a stride's marker against its entry")
    c.add_argument("--strict", action="store_true",
                   help="stop at the first log that cannot be used (else: list it, go on)")
    _format_args(c)
    v = sub.add_parser("crossval", help="accuracy, cross-validated by log",
                       formatter_class=defaults)
    v.add_argument("paths", nargs="+", help="log files, ground folders, or a folder of them")
    v.add_argument("--folds", type=int, default=5, help="folds (logs, never strides, split)")
    v.add_argument("--seed", type=seed_value, default=0,
                   help="seed of the fold assignment, >= 0")
    v.add_argument("--json", type=Path, default=None, help="write the results here")
    v.add_argument("--baseline", action="store_true",
                   help="also cross-validate a net on raw windows of each log, same folds")
    v.add_argument("--baseline-window", type=_positive(float), default=DEFAULT_WINDOW,
                   metavar="S", help="the baseline's window [s] from each log's start")
    _marker_args(v)
    _format_args(v)
    a = p.parse_args(argv)
    try:
        _format(a)  # checks the units before any file is read
        for flag in ("out", "json", "plot"):  # before any work: a run is not done to be lost
            if getattr(a, flag, None) is not None:
                check_output(getattr(a, flag), f"--{flag}")
        if a.cmd == "build":
            run_build(p, a)
        elif a.cmd == "classify":
            run_classify(a)
        else:
            run_crossval(a)
    except (LogError, TableError, OSError, ImportError) as e:
        print(f"rhex-logs: error: {e}", file=sys.stderr)
        return 2
    return 0


def run_build(p: argparse.ArgumentParser, a: argparse.Namespace) -> None:
    if a.out.suffix != ".npz":
        p.error(f"--out must end in .npz, got {str(a.out)!r}")
    failures: list[LogFailure] = []
    logs = read_labelled_logs(a.paths, _format(a), None if a.strict else failures)
    cut = stride_logs(logs, a.k, a.period, a.derivatives, a.align_channel, strict=a.strict,
                      labelled=True, progress=lambda d, n: _progress("strides", d, n))
    report_failures(failures + cut.failures)
    if not cut.logs:
        raise LogError("build: no usable log")
    table = build_table(cut.logs, a.matcher, a.k, a.derivatives,
                        a.period if isinstance(a.period, float) else None, cut.align_channel,
                        periods=cut.periods)
    table.period = cut.consensus
    table.one_clock = a.period is None and cut.consensus is not None and all(
        cut.sources[id(g)] == CONSENSUS for g in cut.logs if g.phase is None and
        g.period is None)
    table.save(a.out)
    if a.json:
        write_json(a.json, {"table": str(a.out), "logs": len(cut.logs), **table.fit_info(),
                            "consensus_period": cut.consensus,
                            "failures": [f.as_dict() for f in failures + cut.failures]})
    sizes = ", ".join(f"{g} ({len(s)})" for g, s in zip(table.labels, table.samples,
                                                        strict=True))
    print(f"wrote {a.out}: {len(table)} grounds from {len(cut.logs)} logs (strides): {sizes}")


def run_classify(a: argparse.Namespace) -> None:
    if a.plot:
        from .plot import plotting

        plotting()  # matplotlib there, before any log is read
    table = load_table(a.table)
    done, failures = classify_paths(a.logs, table, a.period, _format(a), a.strict)
    for path, _, r in done:
        print(summary(path, r))
    report_failures(failures)
    if a.json:
        results = [r for _, _, r in done] + [{"source": f.source, "error": f.reason,
                                               "kind": f.kind} for f in failures]
        write_json(a.json, results if len(a.logs) > 1 else results[0])
    if a.plot:
        from .plot import plot_log

        stems = [Path(path).stem for path, _, _ in done]
        for i, (_, log, r) in enumerate(done):
            stem = stems[i] if stems.count(stems[i]) == 1 else f"{stems[i]}-{i}"
            out = a.plot if len(a.logs) == 1 else \
                a.plot.with_name(f"{a.plot.stem}-{stem}{a.plot.suffix}")
            plot_log(log, r, out, table if isinstance(table, LogTable) else None)
    if not done:
        raise LogError("classify: no log could be classified")


def run_crossval(a: argparse.Namespace) -> None:
    failures: list[LogFailure] = []
    logs = read_labelled_logs(a.paths, _format(a), None if a.strict else failures)
    if not logs:
        report_failures(failures)
        raise LogError("crossval: no log could be read")
    r = cross_validate(logs, a.folds, a.seed, strict=a.strict, failures=failures,
                       progress=_progress, baseline=a.baseline_window if a.baseline else None,
                       matcher=a.matcher, k=a.k, derivatives=a.derivatives, period=a.period,
                       align_channel=a.align_channel)
    report_failures([LogFailure(f["log"], f["reason"]) for f in r["failures"]])
    chosen = Counter(t.get("chosen", a.matcher) for t in r["tables"])
    how = a.matcher if a.matcher != "auto" else "auto, chose " + ", ".join(
        f"{m} in {n} of {len(r['tables'])} folds" for m, n in chosen.most_common())
    print(f"{r['logs']} logs in {r['folds']} folds ({how}): "
          f"{100 * r['per_log_accuracy']:.1f}% of logs right, "
          f"{100 * r['per_stride_accuracy_all']:.1f}% of {r['strides']} strides"
          + ("" if not r["steady_strides"] else
             f" ({100 * r['per_stride_accuracy']:.1f}% of {r['steady_strides']} steady)"))
    if r["lost"]:
        print(f"{r['lost']} logs left out (above); counted as wrong: "
              f"{100 * r['per_log_accuracy_counting_lost']:.1f}% of logs right")
    sources = ", ".join(f"{n} {s}" for s, n in r["period_sources"].items())
    print(f"periods: {sources}" + ("" if r["consensus_period"] is None else
                                   f" (consensus {r['consensus_period']:.4g} s)")
          + f"; markers phased from {alignment(r)}")
    base = r["baseline"]
    if base is not None:
        print(f"baseline (a net on each log's first {base['window_s']:g} s of raw samples, "
              f"same folds): " + ("no log long enough" if base["per_log_accuracy"] is None
                                  else ", ".join(
                                      f"{name} {100 * m['per_log_accuracy']:.1f}%"
                                      for name, m in base["models"].items()) +
                                  f" of {base['logs']} logs right"))
    if a.json:
        write_json(a.json, r)


if __name__ == "__main__":
    raise SystemExit(main())
