"""``rhex-gym``: the package's command line (installed with it).

    rhex-gym walk [--track table1] [--gait default] [--seed 0] [--robot F=V ...] [--sensor S]
    rhex-gym classify [--track mixed] [--gait slow] [--table grounds] [--robot F=V ...] ...
    rhex-gym build-table --out FILE.npz [--stiffness K ...] [--grounds sand mud ...] ...
    rhex-gym log-walk --out FILE.csv [--track table1] [--gait default] [--robot F=V ...] ...
    rhex-gym calibrate --out FILE.npz [--robot FIELD=VALUE ...] [--sensor default] ...
    rhex-gym build-clock-model --out FILE.npz [--episodes 6000] [--epochs 40] [--seed 1]

``walk``: one episode with a fixed gait, per segment. ``classify``: the same walk under the
terrain-label wrapper, each stride's label against the true ground. ``build-table``: a
marker table by simulation (``marker_tables.py``), for the wrapper's ``table=`` argument.
``log-walk``: a walk as a joint log (``walk_logs.py``), the file format of ``rhex-logs``.
``calibrate``: a marker table for one robot from its own walks on known grounds
(``calibration.py``), and what it cost in strides. ``build-clock-model``: the clock model
that labels every stride of any clock sequence (``clock_model_data.build_clock_model``,
``wrappers.core.clock_model``), trained with torch on simulated strides.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from wrappers.logs.cli import seed_value

from ..results_io import check_writable, write_json_atomic
from ..world.gaits import GAIT_LIBRARY
from ..world.grounds import GROUNDS


class Parser(argparse.ArgumentParser):
    """Every error one line (``prog: error: what to fix``), exit status 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def track_spec(value: str) -> str:
    """``--track``: checked now (a preset, a shipped track, uniform:K or a TOML file that
    parses), passed on as given."""
    from ..world.track import resolve_track

    try:
        resolve_track(value)
    except (ValueError, OSError) as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    return value


def add_walk_args(p: argparse.ArgumentParser, track: str = "table1",
                  gait: str = "default") -> None:
    p.add_argument("--track", default=track, type=track_spec,
                   help="track: a preset (table1, mixed, random, ...), a shipped track "
                        "(off_table), uniform:K or FILE.toml")
    p.add_argument("--gait", default=gait, choices=sorted(GAIT_LIBRARY),
                   help="library gait to walk with")
    p.add_argument("--seed", type=seed_value, default=0,
                   help="seed of the reset (and of the track, if random), >= 0")
    p.add_argument("--json", type=Path, default=None, help="write the results here (JSON)")


def add_robot_sensor_args(p: argparse.ArgumentParser, sensor: str = "none") -> None:
    """``--robot FIELD=VALUE ...`` and ``--sensor``: the robot that walks and its encoders."""
    p.add_argument("--robot", type=robot_value, nargs="*", default=[], metavar="FIELD=VALUE",
                   help="the robot: RobotParams fields that differ from the nominal robot, "
                        "e.g. body_mass=3.0 leg_stiffness=4800 (a table made by calibrate "
                        "--robot ... is for that robot)")
    p.add_argument("--sensor", default=sensor, choices=["default", "none"],
                   help="the hip encoders' model: default (sensors.DEFAULT_SENSOR: noise, "
                        "counts, zero offsets) or none (perfect)")


def env_kwargs(a: argparse.Namespace) -> dict:
    """The env arguments of ``--robot`` and ``--sensor`` ({} for the nominal robot and
    perfect encoders)."""
    import dataclasses

    from ..world.params import RobotParams

    kw: dict = {}
    if a.robot:
        kw["robot"] = dataclasses.replace(RobotParams(), **dict(a.robot))
    if a.sensor != "none":
        kw["sensor"] = a.sensor
    return kw


def add_build_table_args(p: argparse.ArgumentParser) -> None:
    from wrappers.core.markers import DEFAULT_K

    p.add_argument("--stiffness", type=float, nargs="*", default=[], help="k_g values [N/m]")
    p.add_argument("--grounds", nargs="*", default=[], choices=list(GROUNDS),
                   help="named grounds of rhex_gym/world/grounds.py")
    p.add_argument("--out", type=Path, required=True, help="write the table here (.npz)")
    p.add_argument("--gaits", nargs="+", default=list(GAIT_LIBRARY), choices=list(GAIT_LIBRARY),
                   help="gaits to build entries for (names from rhex_gym/world/gaits.py)")
    p.add_argument("--k", type=int, default=DEFAULT_K, help="marker samples per stride")
    p.add_argument("--strides", type=int, default=16, help="steady markers averaged per entry")
    p.add_argument("--jobs", type=int, default=None,
                   help="worker processes (None: one per core)")


def run_build_table(p: argparse.ArgumentParser, a: argparse.Namespace):
    """Check the arguments (``p.error``), build, save and report the table."""
    from .marker_tables import build_table

    bad = [s for s in a.stiffness if not (math.isfinite(s) and s > 0)]
    if bad:
        p.error(f"--stiffness values must be positive numbers, got {bad}")
    if a.k < 1 or a.strides < 1:
        p.error(f"--k and --strides must be >= 1, got {a.k}, {a.strides}")
    if not a.stiffness and not a.grounds:
        p.error("give --stiffness values and/or --grounds names")
    grounds = {f"k{s:g}": {"stiffness": s} for s in a.stiffness}
    grounds.update({name: GROUNDS[name] for name in a.grounds})
    table = build_table(a.gaits, grounds, a.k, a.strides, a.jobs)
    table.save(a.out)
    print(f"wrote {a.out}: {table}")
    if table.metadata["no_entry"]:
        print("no entry (falls or diverges): " + ", ".join(table.metadata["no_entry"]))
    if table.metadata["aperiodic"]:
        print("no period-1 steady state (entry = mean of the last strides): "
              + ", ".join(table.metadata["aperiodic"]))
    return table


def robot_value(text: str) -> tuple[str, float]:
    """``--robot FIELD=VALUE``: a RobotParams field and its value."""
    from ..world.variation import ROBOT_FIELDS

    name, sep, value = text.partition("=")
    if not sep or name not in ROBOT_FIELDS:
        raise argparse.ArgumentTypeError(f"must be FIELD=VALUE with FIELD one of "
                                         f"{list(ROBOT_FIELDS)}, got {text!r}")
    try:
        return name, float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{name}: the value must be a number, got "
                                         f"{value!r}") from None


def run_calibrate(a: argparse.Namespace) -> dict:
    """Calibrate, save and report the table and its cost."""
    from .calibration import calibrate

    kw = env_kwargs(a)
    grounds = {name: GROUNDS[name] for name in a.grounds}
    table, cost = calibrate(grounds, a.gaits, kw.get("robot"), a.strides, kw.get("sensor"),
                            seed=a.seed)
    table.save(a.out)
    print(f"wrote {a.out}: {table}; calibration cost {cost['strides']} strides "
          f"({a.strides} steady strides per entry, {len(cost['per_entry'])} entries tried)")
    if cost["no_entry"]:
        print("no entry (falls, or no steady stride): " + ", ".join(cost["no_entry"]))
    return {"table": str(a.out), "strides_walked": cost["strides"],
            "per_entry": cost["per_entry"], "no_entry": cost["no_entry"]}


class DefaultsHelp(argparse.ArgumentDefaultsHelpFormatter):
    """``--help`` with each option's default, but none for a required one."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        return action.help if action.required else super()._get_help_string(action)


def description(doc: str) -> str:
    """A docstring's first line for ``--help``, without reStructuredText's double backticks."""
    return doc.split("\n")[0].replace("``", "")


def main(argv: list[str] | None = None) -> int:
    fmt = DefaultsHelp
    p = Parser(prog="rhex-gym", description=description(__doc__), formatter_class=fmt)
    sub = p.add_subparsers(dest="command", required=True)
    w = sub.add_parser("walk", help="walk a track with a fixed gait", formatter_class=fmt)
    add_walk_args(w)
    add_robot_sensor_args(w)
    c = sub.add_parser("classify", help="label every stride of a walk", formatter_class=fmt)
    add_walk_args(c, track="mixed", gait="slow")
    c.add_argument("--table", default=None,
                   help="marker table: a shipped name (grounds, table1) or a path (None: all "
                        "grounds)")
    add_robot_sensor_args(c)
    b = sub.add_parser("build-table", help="build a marker table by simulation",
                       formatter_class=fmt)
    add_build_table_args(b)
    lw = sub.add_parser("log-walk", help="write a walk as a joint log (.csv or .npz)",
                        formatter_class=fmt)
    add_walk_args(lw)
    add_robot_sensor_args(lw)
    lw.add_argument("--table", default=None,
                    help="marker table of the online labels: a shipped name or a path (None: "
                         "all grounds; another robot needs its own, from calibrate --robot)")
    lw.add_argument("--out", type=Path, required=True, help="the log (.csv or .npz)")
    lw.add_argument("--strides", type=int, default=None, help="stop after this many strides")
    cal = sub.add_parser("calibrate", help="a marker table for one robot, from its own walks",
                         formatter_class=fmt)
    cal.add_argument("--out", type=Path, required=True, help="write the table here (.npz)")
    add_robot_sensor_args(cal, sensor="default")
    cal.add_argument("--strides", type=int, default=8,
                     help="steady strides averaged per entry (after the transient)")
    cal.add_argument("--grounds", nargs="+", default=list(GROUNDS), choices=list(GROUNDS),
                     help="the known grounds walked")
    cal.add_argument("--gaits", nargs="+", default=["slow"], choices=list(GAIT_LIBRARY),
                     help="library gaits to calibrate")
    cal.add_argument("--seed", type=seed_value, default=0, help="seed of the walks, >= 0")
    cal.add_argument("--json", type=Path, default=None, help="write the cost here (JSON)")
    cm = sub.add_parser("build-clock-model", help="train the clock model (any clock sequence)",
                        formatter_class=fmt)
    cm.add_argument("--out", type=Path, required=True, help="write the model here (.npz)")
    cm.add_argument("--episodes", type=int, default=6000, help="training episodes simulated")
    cm.add_argument("--val-episodes", type=int, default=600,
                    help="validation episodes (filter settings, unknown threshold)")
    cm.add_argument("--epochs", type=int, default=40, help="training epochs")
    cm.add_argument("--hidden", type=int, nargs="+", default=[256, 256],
                    help="hidden layer widths")
    cm.add_argument("--seed", type=seed_value, default=1, help="seed of episodes and training")
    cm.add_argument("--jobs", type=int, default=None,
                    help="worker processes (None: one per core)")
    cm.add_argument("--cache", type=Path, default=None,
                    help="directory of simulated episodes: read if there, else written")
    cm.add_argument("--threads", type=int, default=1, help="torch threads for the training")
    a = p.parse_args(argv)
    parser = {"walk": w, "classify": c, "build-table": b, "log-walk": lw,
              "calibrate": cal, "build-clock-model": cm}[a.command]
    try:
        return run(parser, a)
    except (ValueError, TypeError, OSError) as e:  # a user's input the commands refused
        print(f"{parser.prog}: error: {e}", file=sys.stderr)
        return 2


def run(p: argparse.ArgumentParser, a: argparse.Namespace) -> int:
    """The chosen command (``p``: its parser, for errors)."""
    for flag in ("out", "json"):  # before any work: a walk is not run to be lost
        if getattr(a, flag, None) is not None:
            check_writable(getattr(a, flag), f"--{flag}")
    if a.command == "build-clock-model":
        from .clock_model_data import build_clock_model

        if a.episodes < 1 or a.val_episodes < 1 or a.epochs < 1 or min(a.hidden) < 1:
            p.error("--episodes, --val-episodes, --epochs and --hidden must be >= 1")
        if a.jobs is not None and a.jobs < 1 or a.threads < 1:
            p.error("--jobs and --threads must be >= 1")
        model = build_clock_model(a.out, a.episodes, a.val_episodes, a.seed, a.jobs,
                                  tuple(a.hidden), a.epochs, cache=a.cache, threads=a.threads)
        print(f"validation: {100 * model.metadata['validation']['filtered']:.2f}% right "
              "from the 3rd stride on a ground")
        return 0
    if a.command == "calibrate":
        if a.strides < 1:
            p.error(f"--strides must be >= 1, got {a.strides}")
        out = run_calibrate(a)
    elif a.command == "log-walk":
        from wrappers.logs import write_log

        from .walk_logs import walk_log

        if a.out.suffix.lower() not in (".csv", ".npz"):
            p.error(f"--out must end in .csv or .npz, got {str(a.out)!r}")
        if a.strides is not None and a.strides < 1:
            p.error(f"--strides must be >= 1, got {a.strides}")
        log, online = walk_log(a.track, a.gait, a.seed, a.strides, a.table,
                               env_kwargs=env_kwargs(a))
        write_log(log, a.out)
        print(f"wrote {a.out}: {len(online)} strides, {len(log.t)} rows, channels "
              f"{', '.join(log.names)}")
        out = {"log": str(a.out), "strides": len(online)}
    elif a.command == "walk":
        from .walks import print_walk, walk

        out = walk(a.track, a.gait, a.seed, env_kwargs(a))
        print_walk(out)
    elif a.command == "classify":
        from .walks import classify_walk

        out = classify_walk(a.track, a.gait, a.seed, a.table, env_kwargs=env_kwargs(a))
        share = out["correct_fraction"]
        print(f"track {a.track}, gait {a.gait!r}: {out['strides']} strides, {out['steady']} "
              f"steady, {out['scored']} of them on grounds in the table, {out['correct']} "
              "labelled with the true ground"
              + (f" ({100 * share:.1f}%)" if share is not None else ""))
        if out["clocks_simulated"]:
            print(f"the table ({a.table or 'grounds'}) has no entry for gait {a.gait!r}: the "
                  f"wrapper simulated its entries on the table's grounds "
                  f"({out['simulation_seconds']:.1f} s)")
        if out["segments_not_in_table"]:
            where = "; ".join(f"segment {r['segment']}: {r['ground']}"
                              for r in out["segments_not_in_table"])
            print(f"the table ({a.table or 'grounds'}) has no entry for the ground of {where}: "
                  f"no label can name it, so its {out['steady_not_in_table']} steady strides "
                  "are not scored. "
                  "TerrainLabelObservation(env, unknown=True) names a stride whose marker "
                  "lies outside the table 'unknown' instead of the nearest entry.")
    else:
        run_build_table(p, a)
        return 0
    if a.json:
        write_json_atomic(a.json, out)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
