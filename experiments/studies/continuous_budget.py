"""The budget criterion of the continuous study: strides to reach 95% of the ceiling.

    python experiments/studies/continuous_budget.py --runs runs/continuous_ppo \
        [--tracks 10] [--every 1] [--fraction 0.95] [--also 0.9 0.85 0.8] [--seed 0]
        [--curves STORED.json] [--json FILE] [--png FILE]

Every checkpoint of every run in RUNS (``<arm>-s<seed>/checkpoints/ckpt_<steps>_steps.zip``,
and the final ``model.zip``; with ``--every K``, every K-th checkpoint and the final) plays
the first TRACKS held-out random tracks deterministically (``policy_eval.play``, the same
tracks and reset seeds for every policy), under the runs' condition (nominal, or
``rl_study.py --robot-variation/--sensor``'s; one per folder). The ceiling is the
true-ground player of the per-ground best clocks (``results/continuous_ceilings.json``) on
the same tracks under the same condition. Per arm: the seed-mean return at each
checkpoint, and the first checkpoint at which it reaches FRACTION of the ceiling (the budget
criterion), with each seed's own.
A training curve (``curve.csv``) is of the stochastic policy on training tracks; this is of
the deterministic policy on held-out ones, the measure the ceiling is of.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from experiments.evaluate_policies import (  # noqa: E402
    ceiling_clocks,
    runs_action_mode,
    runs_shift,
)
from experiments.policy_eval import LearnedPolicy, TruthPolicy, eval_tracks  # noqa: E402
from experiments.policy_eval import play as play_policies  # noqa: E402
from rhex_gym.results_io import check_writable, machine, write_json_atomic  # noqa: E402

CKPT = re.compile(r"ckpt_(\d+)_steps\.zip$")


def checkpoints(run_dir: Path, every: int = 1) -> list[tuple[int, Path]]:
    """(timesteps, model file) of every ``every``-th checkpoint of a run and its final model,
    by timesteps."""
    found = sorted((int(m.group(1)), p) for p in (run_dir / "checkpoints").glob(
        "ckpt_*_steps.zip") if (m := CKPT.search(p.name)))
    out = dict(found[every - 1::every])
    summary = run_dir / "train_summary.json"
    if (run_dir / "model.zip").exists() and summary.exists():
        out[int(json.loads(summary.read_text())["timesteps"])] = run_dir / "model.zip"
    return sorted(out.items())


def run_curve(run_dir: Path, tracks: list[tuple], seed: int, every: int = 1,
              env: dict | None = None) -> dict:
    """Mean held-out return of each checkpoint of one run (all played in one vector env;
    ``env``: the runs' condition, ``robot_variation`` and ``sensor``)."""
    from experiments.train_sb3 import load_batch_policy

    arm = json.loads((run_dir / "config.json").read_text())["arm"]
    points = checkpoints(run_dir, every)
    if not points:
        raise ValueError(f"{run_dir}: no checkpoints and no finished model.zip")
    policies = [LearnedPolicy(load_batch_policy(run_dir, path)) for _, path in points]
    played = play_policies(arm, policies, tracks, seed, action_mode="continuous",
                           **(env or {}))
    return {"arm": arm, "run": run_dir.name, "timesteps": [t for t, _ in points],
            "mean_return": [float(np.mean([e["return"] for e in eps])) for eps in played],
            "falls": [int(sum(e["fell"] for e in eps)) for eps in played]}


def first_reaching(steps: list[int], values: list[float], target: float) -> int | None:
    """The first timesteps whose value is at least ``target`` (None: never)."""
    return next((s for s, v in zip(steps, values, strict=True) if v >= target), None)


def by_arm(curves: list[dict], target: float) -> dict:
    """Per arm: the seed-mean curve on the checkpoints all its seeds have, and the budget."""
    out: dict[str, dict] = {}
    for arm in dict.fromkeys(c["arm"] for c in curves):
        runs = [c for c in curves if c["arm"] == arm]
        common = sorted(set.intersection(*(set(c["timesteps"]) for c in runs)))
        means = [float(np.mean([c["mean_return"][c["timesteps"].index(t)] for c in runs]))
                 for t in common]
        out[arm] = {"seeds": len(runs), "timesteps": common, "seed_mean_return": means,
                    "strides_to_target": first_reaching(common, means, target),
                    "per_seed_strides_to_target": {
                        c["run"]: first_reaching(c["timesteps"], c["mean_return"], target)
                        for c in runs},
                    "final_seed_mean_return": means[-1] if means else None}
    return out


def plot(result: dict, path: Path) -> None:
    from rhex_gym.results_io import pyplot, save_figure

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for arm, a in result["arms"].items():
        ax.plot(a["timesteps"], a["seed_mean_return"], marker="o", ms=3,
                label=f"{arm} ({a['seeds']} seeds)")
    ax.axhline(result["ceiling"], color="k", lw=1, label="ceiling: box clocks, true ground")
    ax.axhline(result["target"], color="k", lw=1, ls="--",
               label=f"{result['fraction']:.0%} of the ceiling")
    ax.set_xlabel("timesteps (env strides)")
    ax.set_ylabel(f"mean return, {result['tracks']} held-out tracks (deterministic)")
    ax.set_title(result["runs"])
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    save_figure(fig, path)


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--runs", type=Path, default=None,
                   help="a folder of runs <arm>-s<seed> (rl_study.py --action-mode continuous)")
    p.add_argument("--tracks", type=int, default=10, help="held-out tracks played [-]")
    p.add_argument("--every", type=int, default=1,
                   help="play every EVERY-th checkpoint (and the final model) [-]")
    p.add_argument("--fraction", type=float, default=0.95,
                   help="the budget's target, a fraction of the ceiling [-]")
    p.add_argument("--also", type=float, nargs="*", default=[0.9, 0.85, 0.8],
                   help="more fractions of the ceiling, each with its strides [-]")
    p.add_argument("--curves", type=Path, default=None,
                   help="a stored result of this script: its curves and ceiling are used as "
                        "they are (nothing is played), the targets recomputed")
    p.add_argument("--seed", type=int, default=0, help="seed of the episodes (track j: seed + j)")
    p.add_argument("--json", type=Path, default=None, help="write the result here")
    p.add_argument("--png", type=Path, default=None, help="draw the curves here")
    a = p.parse_args(argv)
    if a.every < 1:
        p.error(f"--every must be >= 1, got {a.every}")
    if a.tracks < 1 or not all(0.0 < f <= 1.0 for f in [a.fraction, *a.also]) or a.seed < 0:
        p.error(f"--tracks must be >= 1 ({a.tracks}), --fraction and --also in (0, 1] "
                f"({a.fraction}, {a.also}), --seed >= 0 ({a.seed})")
    for path in (a.json, a.png):
        if path is not None:
            check_writable(path)
    if a.curves is not None:
        keys = ("runs", "condition", "tracks", "every", "seed", "ceiling", "curves")
        try:
            stored = json.loads(a.curves.read_text())
            result = {k: stored[k] for k in keys}
        except (OSError, ValueError, KeyError, TypeError) as e:
            p.error(f"--curves {a.curves}: not a stored result of this script ({e!r}; it "
                    f"needs {', '.join(keys)})")
        result["played_by"] = stored.get("played_by", stored.get("machine"))
        return finish(result, a)
    if a.runs is None:
        p.error("give --runs (a folder of runs to play) or --curves (a stored result)")
    runs = sorted(d for d in a.runs.glob("*-s*") if (d / "config.json").exists())
    if not runs:
        p.error(f"--runs {a.runs}: no runs (<arm>-s<seed>/config.json) there")
    try:
        if runs_action_mode(runs) != "continuous":
            p.error(f"--runs {a.runs}: runs of discrete gaits; the budget is of the continuous "
                    "study (its ceiling is of the continuous clocks)")
        shift = runs_shift(runs)
    except ValueError as e:
        p.error(f"--runs {a.runs}: {e}")
    tracks = eval_tracks(a.tracks, 0)[:a.tracks]  # the held-out tracks only
    truth = play_policies("proprio", [TruthPolicy(ceiling_clocks())], tracks, a.seed,
                          action_mode="continuous", **shift)[0]
    ceiling = float(np.mean([e["return"] for e in truth]))
    curves = []
    for d in runs:
        curves.append(run_curve(d, tracks, a.seed, a.every, shift))
        print(f"{d.name}: " + ", ".join(f"{t}: {v:.2f}" for t, v in zip(
            curves[-1]["timesteps"], curves[-1]["mean_return"], strict=True)), flush=True)
    runs_name = a.runs.resolve()
    runs_name = runs_name.relative_to(ROOT) if runs_name.is_relative_to(ROOT) else runs_name
    result = {"runs": str(runs_name), "condition": shift, "tracks": a.tracks,
              "every": a.every, "seed": a.seed, "ceiling": ceiling, "curves": curves,
              "played_by": machine()}
    return finish(result, a)


def finish(result: dict, a: argparse.Namespace) -> dict:
    """The targets of ``result``'s curves and ceiling; printed, written, drawn."""
    ceiling, curves = result["ceiling"], result["curves"]
    target = a.fraction * ceiling
    result.update({"fraction": a.fraction, "target": target, "arms": by_arm(curves, target),
                   "more_targets": {str(f): {arm: {
                       "strides_to_target": r["strides_to_target"],
                       "per_seed_strides_to_target": r["per_seed_strides_to_target"]}
                       for arm, r in by_arm(curves, f * ceiling).items()} for f in a.also},
                   "machine": machine()})
    for arm, r in result["arms"].items():
        final = r["final_seed_mean_return"]
        more = ", ".join(f"{float(f):.0%}: {m[arm]['strides_to_target']}"
                         for f, m in result["more_targets"].items())
        print(f"{arm}: {r['seeds']} seeds, final "
              f"{'none in common' if final is None else f'{final:.2f}'}, "
              f"{a.fraction:.0%} of the ceiling {ceiling:.2f} at "
              f"{r['strides_to_target']} strides (seeds: {r['per_seed_strides_to_target']}); "
              f"{more}")
    if a.json:
        write_json_atomic(a.json, result)
    if a.png:
        plot(result, a.png)
    return result


if __name__ == "__main__":
    main()
