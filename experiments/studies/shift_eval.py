"""The RL study's trained policies on robots they were not trained on, and the label with a
table recalibrated for each robot.

    python experiments/studies/shift_eval.py [--runs results/rl_long/models] [--tracks 10]
        [--robots 3] [--shifts 0.5 1.0 1.5] [--noise none default double] [--seed 0]
        [--arms proprio label label-dynamic oracle] [--out results/shift]

The policies (``--runs``: trained on the nominal robot with perfect sensors, 5 seeds per arm)
are not retrained. Robots at shift size s: ``--robots`` drawn from ``variation.
DEFAULT_VARIATION``'s ranges scaled by s about 1 (s = 1: the default range, 1.5: outside it);
s = 0 is the nominal robot. For each robot the `label` arm runs twice: with the shipped
nominal table, and with a table calibrated for that robot from its own walks
(``calibration.calibrate``: every library gait on the 8 grounds, 8 steady strides each, the
robot's sensors), which is the modular pipeline's claim: recalibrate the classifier, keep the
policy. Hand-written baselines on the same robots: the best fixed gait of the study, the best
gait per true ground (the nominal robot's best gaits), and the label-driven policy with each
table. Every policy plays the same ``--tracks`` held-out tracks (``grounds.
heldout_track_seed``). The noise levels (``sensors``) apply to the robots of shift 1.

Resumable: each robot's row goes to ``shift_eval.partial.json`` as it is done, and a rerun
of the same evaluation (runs, tracks, robots, shifts, seed) reuses it. Writes
``shift_eval.json`` (per run, robot, level and track) and ``shift_eval.png`` (return
against the shift size, one line per arm: the mean over robots and tracks, with the 95%
interval over the 5 seeds) into ``--out``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import numpy as np  # noqa: E402

from experiments.evaluate_policies import (  # noqa: E402
    FIXED_CANDIDATES,
    GAITS,
    best_gaits,
    file_hash,
    interval,
    terrain_layout,
)
from experiments.policy_eval import (  # noqa: E402
    FixedGait,
    LabelPolicy,
    LearnedPolicy,
    TruthPolicy,
    play,
)
from experiments.studies.classifier_shift import NOISE, widened  # noqa: E402
from rhex_gym.bridge.arms import STUDY_GAITS  # noqa: E402
from rhex_gym.bridge.calibration import calibrate  # noqa: E402
from rhex_gym.results_io import machine, write_json_atomic  # noqa: E402
from rhex_gym.world.grounds import GROUNDS  # noqa: E402
from rhex_gym.world.params import RobotParams  # noqa: E402
from rhex_gym.world.track import heldout_track_seed, track_from_seed  # noqa: E402
from rhex_gym.world.variation import DEFAULT_VARIATION, draw_robot, robot_info  # noqa: E402

ARMS = ("proprio", "label", "label-dynamic", "oracle")
CALIBRATION_STRIDES = 8


def shift_robots(sizes: list[float], count: int, seed: int) -> list[tuple[float, RobotParams]]:
    rng = np.random.default_rng(seed)
    out = [(0.0, RobotParams())]
    for s in sizes:
        out += [(s, draw_robot(RobotParams(), widened(DEFAULT_VARIATION, s), rng))
                for _ in range(count)]
    return out


def returns(episodes: list[dict]) -> float:
    return float(np.mean([e["return"] for e in episodes]))


def evaluate_robot(robot: RobotParams, sensor, runs: dict, tracks: list, seed: int) -> dict:
    """Every run (``runs``: arm -> run folders, the arms to play) and baseline on one robot:
    policy name -> per-run mean returns."""
    from experiments.train_sb3 import load_batch_policy

    kw = {"reset_options": {"robot": robot_info(robot)}, "sensor": sensor}
    table, cost = calibrate(GROUNDS, list(STUDY_GAITS), robot, CALIBRATION_STRIDES, sensor,
                            seed=seed + 1)
    out: dict = {"calibration_strides": cost["strides"], "no_entry": cost["no_entry"]}
    for arm in runs:
        acts = [LearnedPolicy(load_batch_policy(d)) for d in runs[arm]]
        tables = {"label": None, "label, recalibrated": table} if arm == "label" else {arm: None}
        for name, t in tables.items():
            extra = {"label_table": t} if arm == "label" else {}
            played = play(arm, acts, tracks, seed, **kw, **extra)
            out[name] = [returns(eps) for eps in played]
    best = best_gaits()
    fixed = [GAITS.index(g) for g in FIXED_CANDIDATES]
    played = play("proprio", [FixedGait(i) for i in fixed] + [TruthPolicy(best)], tracks, seed,
                  **kw)
    out["baseline: best fixed gait"] = [max(returns(e) for e in played[:len(fixed)])]
    out["baseline: best gait per true ground"] = [returns(played[-1])]
    n_inner, n_labels, _, names = terrain_layout("label")
    for name, t in (("nominal table", None), ("recalibrated table", table)):
        hand = LabelPolicy(best, names, slice(n_inner, n_inner + n_labels), fixed[0])
        out[f"baseline: label-driven, {name}"] = [returns(
            play("label", [hand], tracks, seed, label_table=t, **kw)[0])]
    return out


def summarise(rows: list[dict]) -> dict:
    """Per (level, shift) and policy: the mean over robots of each run's return, then the mean
    and 95% interval over runs (seeds); for each learned arm also its difference from
    ``proprio``, paired by seed (the same robots and tracks)."""
    out: dict = {}
    for level in sorted({r["noise"] for r in rows}):
        for s in sorted({r["shift"] for r in rows if r["noise"] == level}):
            sel = [r for r in rows if r["noise"] == level and r["shift"] == s]
            cell = {}
            for name in sel[0]["returns"]:
                per_run = np.mean([r["returns"][name] for r in sel], axis=0)
                mean, half = interval(list(per_run))
                cell[name] = {"mean": mean, "ci95_half_width": half,
                              "per_run": [float(x) for x in per_run]}
            base = cell["proprio"]["per_run"] if "proprio" in cell else None
            for name, c in cell.items():  # paired by seed: the same robots and tracks
                if base is not None and not name.startswith("baseline") and name != "proprio":
                    m, h = interval([a - b for a, b in zip(c["per_run"], base, strict=True)])
                    c["minus_proprio"] = {"mean": m, "ci95_half_width": h}
            out[f"{level}/{s:g}"] = cell
    return out


def trained_on(env: dict | None) -> str:
    """How the runs were trained, for the figure's title."""
    if not env:
        return "on the nominal robot with perfect sensors"
    return "on robots that vary" * bool(env.get("robot_variation")) + \
        (" with the default sensor model" if env.get("sensor") else " with perfect sensors")


def plot(summary: dict, path: Path, trained: str = trained_on(None)) -> None:
    """Left: return against the shift size, perfect sensors. Right: against the sensor level,
    at shift 1 (the default range). One line per arm (95% band over seeds), baselines dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8), sharey=True,
                             gridspec_kw={"width_ratios": [3, 2]})
    panels = (([k for k in summary if k.startswith("none/")],
               lambda k: float(k.split("/")[1]),
               "shift size (x the default range of robot parameters; 0: nominal)",
               "perfect sensors"),
              ([k for k in (f"{lv}/1" for lv in ("none", "default", "double")) if k in summary],
               None, "sensor level", "shift 1 (robots of the default range)"))
    for ax, (keys, xof, xlabel, title) in zip(axes, panels, strict=True):
        if not keys:
            continue
        xs = [xof(k) for k in keys] if xof else list(range(len(keys)))
        for name in summary[keys[0]]:
            means = np.array([summary[k][name]["mean"] for k in keys])
            half = np.nan_to_num(np.array([summary[k][name]["ci95_half_width"] for k in keys]))
            dashed = name.startswith("baseline")
            ax.plot(xs, means, "--" if dashed else "-", marker="o", label=name)
            if not dashed:
                ax.fill_between(xs, means - half, means + half, alpha=0.08)
        if not xof:
            ax.set_xticks(xs, [k.split("/")[0] for k in keys])
        ax.set_xlabel(xlabel)
        ax.set_title(title)
    axes[0].set_ylabel("return per held-out track (mean of robots, 5 seeds)")
    axes[1].legend(fontsize=7, loc="lower left")
    fig.suptitle(f"Policies trained {trained}, elsewhere")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def refresh(path: Path) -> dict:
    """The summary and figure of a stored ``shift_eval.json`` again, from its rows."""
    out = json.loads(path.read_text())
    out["summary"] = summarise(out["rows"])
    write_json_atomic(path, out)
    plot(out["summary"], path.with_suffix(".png"), trained_on(out.get("trained_env")))
    return out


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0].replace("``", ""),
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--runs", type=Path, default=Path("results/rl_long/models"),
                   help="folder of the trained runs (<arm>-s<seed>)")
    p.add_argument("--tracks", type=int, default=10, help="held-out tracks")
    p.add_argument("--robots", type=int, default=3, help="robots per shift size")
    p.add_argument("--shifts", type=float, nargs="+", default=[0.5, 1.0, 1.5],
                   help="shift sizes (x the default range)")
    p.add_argument("--noise", nargs="+", default=["none", "default", "double"],
                   choices=list(NOISE), help="sensor levels (other than none: at shift 1)")
    p.add_argument("--seed", type=int, default=0, help="seed of the robots and the resets")
    p.add_argument("--arms", nargs="+", default=list(ARMS), choices=ARMS, help="arms to play")
    p.add_argument("--out", type=Path, default=Path("results/shift"), help="output folder")
    a = p.parse_args(argv)
    runs = {arm: sorted(a.runs.glob(f"{arm}-s*")) for arm in a.arms}
    missing = [arm for arm, r in runs.items() if not r]
    if missing:
        p.error(f"--runs: {a.runs} has no runs of {missing}")
    if a.tracks < 1 or a.robots < 1:
        p.error("--tracks and --robots must be >= 1")
    from experiments.train_sb3 import run_gaits

    other = [d.name for r in runs.values() for d in r
             if run_gaits(json.loads((d / "config.json").read_text())) != list(STUDY_GAITS)]
    if other:  # its calibrations, baselines and envs are of the study's gaits
        p.error(f"--runs: {other} were trained with other gaits than the study's "
                f"{list(STUDY_GAITS)}; shift_eval plays the study's only")
    tracks = [("held_out", track_from_seed("random", heldout_track_seed(k)))
              for k in range(a.tracks)]
    # each robot's row is kept as it is done, and reused by a rerun of the same evaluation
    partial = a.out / "shift_eval.partial.json"
    key = {"runs": {arm: [[d.name, file_hash(d / "model.zip")] for d in r]
                    for arm, r in runs.items()},
           "tracks": a.tracks, "robots": a.robots, "shifts": a.shifts, "seed": a.seed}
    done = []
    if partial.exists():
        stored = json.loads(partial.read_text())
        done = stored["rows"] if stored.get("key") == key else []
    rows = []
    for level in a.noise:
        robots = shift_robots(a.shifts, a.robots, a.seed)
        if level != "none":
            robots = [(s, r) for s, r in robots if s in (0.0, 1.0)]
        for s, robot in robots:
            old = [r for r in done if (r["noise"], r["shift"], r["robot"])
                   == (level, s, dataclasses.asdict(robot))]
            if old:
                rows.append(old[0])
                continue
            res = evaluate_robot(robot, NOISE[level], runs, tracks, a.seed)
            rows.append({"noise": level, "shift": s, "robot": dataclasses.asdict(robot),
                         "calibration_strides": res.pop("calibration_strides"),
                         "no_entry": res.pop("no_entry"), "returns": res})
            a.out.mkdir(parents=True, exist_ok=True)
            write_json_atomic(partial, {"key": key,
                                        "rows": rows + [r for r in done if r not in rows]})
            print(f"{level}, shift {s:g}: " + ", ".join(
                f"{k} {np.mean(v):.2f}" for k, v in res.items()), flush=True)
    summary = summarise(rows)
    a.out.mkdir(parents=True, exist_ok=True)
    trained_env = json.loads((runs[a.arms[0]][0] / "config.json").read_text()).get("env")
    out = {"runs": {arm: [d.name for d in r] for arm, r in runs.items()}, "tracks": a.tracks,
           "trained_env": trained_env,
           "robots_per_shift": a.robots, "shifts": a.shifts, "seed": a.seed,
           "calibration_strides_per_entry": CALIBRATION_STRIDES, "rows": rows,
           "summary": summary, "machine": machine()}
    write_json_atomic(a.out / "shift_eval.json", out)
    partial.unlink(missing_ok=True)  # the whole evaluation is in shift_eval.json now
    plot(summary, a.out / "shift_eval.png", trained_on(trained_env))
    print(json.dumps({k: {n: round(v["mean"], 2) for n, v in c.items()}
                      for k, c in summary.items()}, indent=1))
    return out


if __name__ == "__main__":
    main()
