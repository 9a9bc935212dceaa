"""``rhex-logs``: classify the joint logs of a periodic legged robot (installed with the
package).

    rhex-logs build LOGS_OR_FOLDERS... --out TABLE.npz [--matcher template|learned] [--k 32]
        [--derivatives] [--period S] [--align-channel 0]
    rhex-logs classify LOG... --table TABLE [--period S] [--json OUT] [--plot OUT.png]
    rhex-logs crossval LOGS_OR_FOLDERS... [--folds 5] [--seed 0] [--matcher ...] [--json OUT]

``build``: a table from labelled logs (a ``label`` column, a ``# label:`` header, or one
folder per ground). ``classify``: per-stride labels, steady flags and the per-log label, as
JSON and a plot; ``--table`` is a table made by ``build``, or, for the env's own logs
(``rhex-gym log-walk``), a marker table of the wrapper (a shipped name such as ``grounds``
or an ``.npz`` of ``rhex-gym build-table``). ``crossval``: accuracy per log and per stride,
cross-validated by log. File format: ``wrappers/logs/io.py``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from ..table import TableError
from .classify import build_table, classify_log
from .crossval import cross_validate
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
from .log_table import LOG_MATCHERS, LogTable
from .strides import DEFAULT_LOG_K, periodic_part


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
                   help=f"the time column (default: the first of {list(TIME_NAMES)} present)")
    g.add_argument("--time-unit", default="s", choices=sorted(TIME_UNITS), help="its unit")
    g.add_argument("--channels", nargs="+", default=None, metavar="NAME_OR_PATTERN",
                   help="the joint channels (names or patterns such as 'hip_*'; default: "
                        "every other column)")
    g.add_argument("--phase-column", default=PHASE, help="the clock phase column, if any")
    g.add_argument("--phase-unit", default="cycles", choices=sorted(PHASE_UNITS),
                   help="its unit")
    g.add_argument("--label-column", default=LABEL, help="the ground label column, if any")


def _format(a: argparse.Namespace) -> LogFormat:
    return LogFormat(a.time_column, a.time_unit, tuple(a.channels) if a.channels else None,
                     a.phase_column, a.phase_unit, a.label_column)


def _marker_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--matcher", default="template", choices=LOG_MATCHERS,
                   help="Eq. 9 template distance, or shrinkage LDA")
    p.add_argument("--k", type=_positive(int), default=DEFAULT_LOG_K, help="marker bins per "
                   "stride")
    p.add_argument("--derivatives", action="store_true",
                   help="append each channel's time derivative to the marker (Eq. 8's speeds)")
    p.add_argument("--period", type=_positive(float), default=None,
                   help="gait period [s] (default: the phase channel, the log's header, or "
                        "estimated from the signal)")
    p.add_argument("--align-channel", type=int, default=0,
                   help="without a phase channel, strides start at this channel's peak")


def write_json(path: Path, obj) -> None:
    _write_atomic(path, (json.dumps(obj, indent=1) + "\n").encode())


def load_table(spec: str):
    """A log table, or the wrapper's marker table (a shipped name or an .npz path)."""
    from ..observation import SHIPPED_TABLES, shipped_tables
    from ..table import MarkerTable

    if spec in shipped_tables():
        return MarkerTable.load(SHIPPED_TABLES / f"{spec}.npz")
    if not Path(spec).is_file():
        raise LogError(f"--table: no file {spec!r}; a table of `rhex-logs build`, or a "
                       f"shipped marker table: {shipped_tables()}")
    try:
        return LogTable.load(spec)
    except LogError:
        return MarkerTable.load(spec)


def classify_one(path: str, table, period: float | None, fmt: LogFormat | None = None) -> dict:
    from ..table import MarkerTable
    from .env_logs import classify_env_log, is_env_log

    log = read_log(path, fmt=fmt)
    if isinstance(table, LogTable):
        return classify_log(log, table, period).as_dict()
    if not is_env_log(log):
        raise LogError(f"{path}: a marker table of the wrapper classifies the env's own logs "
                       "(rhex-gym log-walk); build a table from labelled logs of this robot "
                       "with `rhex-logs build`")
    assert isinstance(table, MarkerTable)
    labs = classify_env_log(log, table)
    names = {i: table.terrain_name(i) for i in table.terrain_ids}
    steady = [lab for lab in labs if lab.steady and lab.stride_label in names]
    votes = [names[lab.stride_label] for lab in steady]
    log_label = max(set(votes), key=votes.count) if votes else ""
    return {"source": path, "labels": [names.get(lab.stride_label, "") for lab in labs],
            "steady": [lab.steady for lab in labs], "log_label": log_label,
            "agreement": votes.count(log_label) / len(votes) if votes else None,
            "stiffness_estimate": [None if math.isnan(lab.estimate) else lab.estimate
                                   for lab in labs]}


def plot_log(path: str, result: dict, out: Path, fmt: LogFormat | None = None) -> None:
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise LogError('--plot needs matplotlib: pip install "rhex_gym[plot]"') from None
    log = read_log(path, fmt=fmt)
    fig, ax = plt.subplots(figsize=(9, 3.2))
    x = periodic_part(log)
    for c, name in enumerate(log.names):
        ax.plot(log.t, x[:, c], lw=0.8, label=name)
    starts = result.get("starts") or []
    grounds = sorted(set(result["labels"]))
    colours = {g: plt.cm.tab10(i % 10) for i, g in enumerate(grounds)}
    for i, lab in enumerate(result["labels"][:max(0, len(starts) - 1)]):
        ax.axvspan(starts[i], starts[i + 1], color=colours[lab],
                   alpha=0.25 if result["steady"][i] else 0.08, lw=0)
        ax.text(0.5 * (starts[i] + starts[i + 1]), ax.get_ylim()[1], lab, ha="center",
                va="top", fontsize=7)
    ax.set_xlabel("t [s]")
    ax.set_title(f"{Path(path).name}: {result['log_label']} (shaded: strides by label, dark: "
                 "steady)", fontsize=9)
    ax.legend(fontsize=7, loc="lower right", ncol=min(4, len(log.names)))
    fig.tight_layout()
    tmp = out.with_name(f".{out.stem}.partial{out.suffix}")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="rhex-logs", description=" ".join(
        __doc__.split("\n\n")[0].replace("``", "").split()))
    sub = p.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("build", help="a table from labelled logs")
    b.add_argument("paths", nargs="+", help="log files, ground folders, or a folder of them")
    b.add_argument("--out", type=Path, required=True, help="the table (.npz)")
    _marker_args(b)
    _format_args(b)
    c = sub.add_parser("classify", help="per-stride and per-log labels of logs")
    c.add_argument("logs", nargs="+", help=".csv or .npz logs")
    c.add_argument("--table", required=True, help="a table of `rhex-logs build`, or a marker "
                   "table of the wrapper for the env's own logs")
    c.add_argument("--period", type=_positive(float), default=None, help="gait period [s]")
    c.add_argument("--json", type=Path, default=None, help="write the results here")
    c.add_argument("--plot", type=Path, default=None,
                   help="a PNG per log (LOG's name appended when several logs)")
    _format_args(c)
    v = sub.add_parser("crossval", help="accuracy, cross-validated by log")
    v.add_argument("paths", nargs="+", help="log files, ground folders, or a folder of them")
    v.add_argument("--folds", type=int, default=5, help="folds (logs, never strides, split)")
    v.add_argument("--seed", type=int, default=0, help="seed of the fold assignment")
    v.add_argument("--json", type=Path, default=None, help="write the results here")
    _marker_args(v)
    _format_args(v)
    a = p.parse_args(argv)
    try:
        _format(a)  # checks the units before any file is read
        if a.cmd == "build":
            if a.out.suffix != ".npz":
                p.error(f"--out must end in .npz, got {str(a.out)!r}")
            logs = read_labelled_logs(a.paths, _format(a))
            table = build_table(logs, a.matcher, a.k, a.derivatives, a.period, a.align_channel)
            table.save(a.out)
            sizes = ", ".join(f"{g} ({len(s)})" for g, s in zip(table.labels, table.samples,
                                                                strict=True))
            print(f"wrote {a.out}: {len(table)} grounds (steady strides): {sizes}")
        elif a.cmd == "classify":
            table = load_table(a.table)
            results = []
            for path in a.logs:
                r = classify_one(path, table, a.period, _format(a))
                results.append(r)
                print(f"{path}: {r['log_label'] or '-'} ({sum(r['steady'])} of "
                      f"{len(r['steady'])} strides steady)")
                if a.plot:
                    out = a.plot if len(a.logs) == 1 else \
                        a.plot.with_name(f"{a.plot.stem}-{Path(path).stem}{a.plot.suffix}")
                    plot_log(path, r, out, _format(a))
            if a.json:
                write_json(a.json, results if len(results) > 1 else results[0])
        else:
            logs = read_labelled_logs(a.paths, _format(a))
            r = cross_validate(logs, a.folds, a.seed, matcher=a.matcher, k=a.k,
                               derivatives=a.derivatives, period=a.period,
                               align_channel=a.align_channel)
            stride = r["per_stride_accuracy"]
            print(f"{r['logs']} logs in {r['folds']} folds: {100 * r['per_log_accuracy']:.1f}% "
                  f"of logs right, " + ("no steady stride" if stride is None else
                                         f"{100 * stride:.1f}% of {r['steady_strides']} "
                                         "steady strides"))
            if a.json:
                write_json(a.json, r)
    except (LogError, TableError, OSError) as e:
        print(f"rhex-logs: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
