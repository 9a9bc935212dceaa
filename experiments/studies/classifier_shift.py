"""The classifier on robots that differ from the table's: the nominal table against one
calibrated for each robot, at several sensor-noise levels.

    python experiments/studies/classifier_shift.py [--robots 8] [--outside 4] [--gait slow]
        [--strides 2 4 8 16] [--seed 0] [--json results/classifier_shift.json]

Robots: the nominal one, ``--robots`` drawn from ``variation.DEFAULT_VARIATION`` (inside the
range) and ``--outside`` from the same ranges widened 1.5x about 1 (outside it). Noise levels:
perfect sensors, ``sensors.DEFAULT_SENSOR``, and twice its noise and offset. For each robot
and level: the static accuracy (steady strides labelled with the true ground) of one walk of
the mixed track with ``--gait``, with the shipped nominal table (``grounds``) and with a table
calibrated for that robot from ``N`` steady strides per ground (``calibration.calibrate``, on
the 8 grounds, the same sensor), for each N of ``--strides``; and the calibration's cost in
strides walked. The calibration walks are seeded apart from the evaluation walk. With
``--covering M``: also one table for every robot, ``calibration.covering_table`` of M other
robots drawn from the default range (8 steady strides per ground, the same sensor).
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import numpy as np  # noqa: E402

from rhex_gym.bridge.calibration import calibrate, covering_table  # noqa: E402
from rhex_gym.bridge.walks import classify_walk  # noqa: E402
from rhex_gym.results_io import machine, write_json_atomic  # noqa: E402
from rhex_gym.world.grounds import GROUNDS  # noqa: E402
from rhex_gym.world.params import RobotParams  # noqa: E402
from rhex_gym.world.sensors import DEFAULT_SENSOR  # noqa: E402
from rhex_gym.world.variation import DEFAULT_VARIATION, draw_robot  # noqa: E402
from wrappers.core.table import MarkerTable  # noqa: E402
from wrappers.gym.observation import DEFAULT_TABLE  # noqa: E402

NOISE = {"none": None, "default": DEFAULT_SENSOR,
         "double": dataclasses.replace(DEFAULT_SENSOR, angle_noise=2 * DEFAULT_SENSOR.angle_noise,
                                       offset=2 * DEFAULT_SENSOR.offset)}


def widened(ranges: dict, factor: float) -> dict:
    return {k: (1.0 - factor * (1.0 - lo), 1.0 + factor * (hi - 1.0))
            for k, (lo, hi) in ranges.items()}


def robots(inside: int, outside: int, seed: int) -> list[tuple[str, RobotParams]]:
    rng = np.random.default_rng(seed)
    out = [("nominal", RobotParams())]
    out += [("inside", draw_robot(RobotParams(), DEFAULT_VARIATION, rng)) for _ in range(inside)]
    wide = widened(DEFAULT_VARIATION, 1.5)
    out += [("outside", draw_robot(RobotParams(), wide, rng)) for _ in range(outside)]
    return out


def accuracy(out: dict) -> float:
    return out["correct"] / out["steady"] if out["steady"] else float("nan")


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--robots", type=int, default=8, help="robots drawn inside the range")
    p.add_argument("--outside", type=int, default=4, help="robots drawn from 1.5x the range")
    p.add_argument("--gait", default="slow", help="library gait of the walks and the tables")
    p.add_argument("--strides", type=int, nargs="+", default=[2, 4, 8, 16],
                   help="steady strides per ground of the calibrations")
    p.add_argument("--covering", type=int, default=0,
                   help="M > 0: also a table covering the range, from M other robots")
    p.add_argument("--seed", type=int, default=0, help="seed of the robots and walks")
    p.add_argument("--json", type=Path, default=None, help="write the results here (JSON)")
    a = p.parse_args(argv)
    if a.robots < 0 or a.outside < 0 or min(a.strides) < 1 or a.covering < 0:
        p.error("--robots, --outside and --covering must be >= 0, --strides >= 1")
    nominal = MarkerTable.load(DEFAULT_TABLE)
    rows, covering = [], {}
    cover_rng = np.random.default_rng([a.seed, 1])  # apart from the evaluated robots
    cover_robots = [draw_robot(RobotParams(), DEFAULT_VARIATION, cover_rng)
                    for _ in range(a.covering)]
    for level, sensor in NOISE.items():
        cover = None
        if cover_robots:
            cover, cost = covering_table(GROUNDS, [a.gait], cover_robots, 8, sensor,
                                         seed=a.seed + 1)
            covering[level] = {"strides_walked": cost["strides"], "no_entry": cost["no_entry"]}
        for kind, robot in robots(a.robots, a.outside, a.seed):
            kw = {"robot": robot, "sensor": sensor}
            row = {"noise": level, "kind": kind, "robot": dataclasses.asdict(robot),
                   "nominal_table": accuracy(classify_walk("mixed", a.gait, a.seed, nominal,
                                                           env_kwargs=kw)),
                   "calibrated": {}}
            if cover is not None:
                row["covering_table"] = accuracy(classify_walk("mixed", a.gait, a.seed, cover,
                                                               env_kwargs=kw))
            for n in a.strides:
                # the calibration walks draw their own noise (seed + 1), not the evaluation's
                table, cost = calibrate(GROUNDS, [a.gait], robot, n, sensor, seed=a.seed + 1)
                acc = accuracy(classify_walk("mixed", a.gait, a.seed, table, env_kwargs=kw))
                row["calibrated"][str(n)] = {"accuracy": acc, "strides_walked": cost["strides"],
                                             "no_entry": cost["no_entry"]}
            rows.append(row)
    summary = {}
    for level in NOISE:
        for kind in ("nominal", "inside", "outside"):
            sel = [r for r in rows if r["noise"] == level and r["kind"] == kind]
            if not sel:
                continue
            s = {"robots": len(sel), "nominal_table_min": min(r["nominal_table"] for r in sel),
                 "nominal_table_median": statistics.median(r["nominal_table"] for r in sel)}
            if cover_robots:
                s["covering_min"] = min(r["covering_table"] for r in sel)
                s["covering_median"] = statistics.median(r["covering_table"] for r in sel)
            for n in a.strides:
                accs = [r["calibrated"][str(n)]["accuracy"] for r in sel]
                cost = [r["calibrated"][str(n)]["strides_walked"] for r in sel]
                s[f"calibrated_{n}_min"] = min(accs)
                s[f"calibrated_{n}_median"] = statistics.median(accs)
                s[f"calibrated_{n}_strides_median"] = statistics.median(cost)
            summary[f"{level}/{kind}"] = s
    print(f"steady strides right on the mixed track, gait {a.gait!r} (min / median over robots)")
    head = "  ".join(f"N={n}" for n in a.strides)
    print(f"{'noise/robots':18s} {'nominal table':>15s}   calibrated, N steady strides per "
          f"ground: {head} (strides walked, median)")
    for key, s in summary.items():
        cells = "  ".join(f"{100 * s[f'calibrated_{n}_min']:.1f}/"
                          f"{100 * s[f'calibrated_{n}_median']:.1f} "
                          f"({s[f'calibrated_{n}_strides_median']:.0f})" for n in a.strides)
        cover = (f"   covering {100 * s['covering_min']:.1f}/{100 * s['covering_median']:.1f}"
                 if cover_robots else "")
        print(f"{key:18s} {100 * s['nominal_table_min']:6.1f}/"
              f"{100 * s['nominal_table_median']:5.1f}   {cells}{cover}")
    for level, c in covering.items():
        print(f"covering table ({a.covering} robots), {level} sensors: {c['strides_walked']} "
              "strides walked")
    out = {"gait": a.gait, "seed": a.seed, "strides": a.strides, "rows": rows,
           "summary": summary, "covering": {"robots": a.covering, **covering},
           "machine": machine()}
    if a.json:
        write_json_atomic(a.json, out)
    return out


if __name__ == "__main__":
    main()
