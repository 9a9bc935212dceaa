"""Learning curves of the study's runs: every arm's mean return against timesteps, with its
95% band over seeds, and the budget criterion.

A run's curve (``train_sb3.py``'s ``curve.csv``) has one row per rollout: the training
episodes that ended in it. Curves are averaged in windows of ``WINDOW`` timesteps (episode-
weighted), then over seeds.

The budget criterion: an arm's curve has flattened when its seed-mean return over the last
fifth of the budget is within ``FLAT`` (relative) of the fifth before it.

``rl_study.py`` calls it for its own runs; for any trained runs (``<arm>-s<seed>`` folders
with a ``curve.csv``, e.g. the randomised ones of ``docs/robots_and_sensors.md``):

    python experiments/rl_curves.py --runs results/shift/dr/models --budget 327680 \
        --json results/shift/dr/rl_curves.json --plot results/shift/dr/rl_curves.png
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from experiments.evaluate_policies import t95  # noqa: E402
from rhex_gym.results_io import pyplot, save_figure, write_json_atomic  # noqa: E402

WINDOW = 20480  # [timesteps]
FLAT = 0.02  # relative change between the last two fifths of the budget


def read_curve(path: Path) -> list[dict]:
    from experiments.train_sb3 import read_curve as read

    return read(path.parent, path.name) if path.exists() else []


def windowed(rows: list[dict], edges: np.ndarray) -> np.ndarray:
    """Episode-weighted mean return of a run in each window [edges[i], edges[i+1])."""
    out = np.full(len(edges) - 1, math.nan)
    t = np.array([r["timesteps"] for r in rows])
    n = np.array([r["episodes"] for r in rows], float)
    m = np.nan_to_num(np.array([r["mean_return"] for r in rows], float))
    for i in range(len(out)):
        sel = (t > edges[i]) & (t <= edges[i + 1])
        if n[sel].sum() > 0:
            out[i] = float((n[sel] * m[sel]).sum() / n[sel].sum())
    return out


def by_arm(curves: dict[str, Path]) -> dict[str, list[list[dict]]]:
    """Run name ``<arm>-s<seed>`` -> curve, grouped by arm."""
    arms: dict[str, list] = {}
    for name, path in curves.items():
        arms.setdefault(name.rsplit("-s", 1)[0], []).append(read_curve(path))
    return arms


def mean_band(runs: list[list[dict]], edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per window: the mean over seeds and the 95% half-width (Student t)."""
    w = np.array([windowed(r, edges) for r in runs])
    ok = np.isfinite(w)
    k = ok.sum(axis=0)
    mean = np.where(k > 0, np.nansum(w, axis=0) / np.maximum(k, 1), math.nan)
    sd = np.array([np.nanstd(w[:, i], ddof=1) if k[i] > 1 else math.nan
                   for i in range(w.shape[1])])
    t = np.array([t95(int(ki) - 1) if ki > 1 else math.nan for ki in k])
    return mean, t * sd / np.sqrt(np.maximum(k, 1))


def budget_check(curves: dict[str, Path], budget: int) -> dict:
    """Per arm: the seed-mean return over the last two fifths of the budget and whether the
    curve has flattened (``FLAT``)."""
    out = {}
    for arm, runs in by_arm(curves).items():
        edges = np.linspace(0, budget, 6)
        mean, _ = mean_band(runs, edges)
        fourth, last = float(mean[3]), float(mean[4])
        change = (last - fourth) / abs(fourth) if fourth and math.isfinite(fourth) else math.nan
        out[arm] = {"fourth_fifth_return": fourth, "last_fifth_return": last,
                    "relative_change": change,
                    "flattened": bool(math.isfinite(change) and abs(change) <= FLAT)}
    return {"criterion": f"seed-mean return over the last fifth of the budget within "
                         f"{FLAT:.0%} of the fifth before", "budget": budget, "arms": out}


def plot_curves(curves: dict[str, Path], path: Path) -> None:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    arms = by_arm(curves)
    last = max((r[-1]["timesteps"] for runs in arms.values() for r in runs if r), default=1)
    edges = np.arange(0, last + WINDOW, WINDOW)
    mid = 0.5 * (edges[1:] + edges[:-1])
    for arm, runs in arms.items():
        mean, half = mean_band(runs, edges)
        line, = ax.plot(mid, mean, label=f"{arm} ({len(runs)} seeds)")
        ax.fill_between(mid, mean - np.nan_to_num(half), mean + np.nan_to_num(half),
                        color=line.get_color(), alpha=0.2)
    ax.set_xlabel("timesteps (env strides)")
    ax.set_ylabel("training episode return (stochastic policy)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    save_figure(fig, path)


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--runs", type=Path, required=True,
                   help="a folder of runs <arm>-s<seed>/curve.csv (train_sb3.py --out)")
    p.add_argument("--budget", type=int, required=True, help="timesteps per run")
    p.add_argument("--json", type=Path, default=None, help="write the budget check here")
    p.add_argument("--plot", type=Path, default=None, help="write the curves here (.png)")
    a = p.parse_args(argv)
    if a.budget < 5:
        p.error(f"--budget must be >= 5 timesteps, got {a.budget}")
    curves = {d.name: d / "curve.csv" for d in sorted(a.runs.glob("*-s*"))
              if (d / "curve.csv").exists()}
    if not curves:
        p.error(f"--runs {a.runs}: no <arm>-s<seed>/curve.csv there")
    out = budget_check(curves, a.budget)
    print(f"{out['criterion']} (budget {a.budget:,} timesteps):")
    for arm, r in out["arms"].items():
        print(f"  {arm:<15} {r['fourth_fifth_return']:7.2f} -> {r['last_fifth_return']:7.2f} "
              f"({100 * r['relative_change']:+.1f}%): "
              f"{'flattened' if r['flattened'] else 'not flattened'}")
    if a.json:
        write_json_atomic(a.json, {**out, "runs": sorted(curves)})
    if a.plot:
        plot_curves(curves, a.plot)
    return out


if __name__ == "__main__":
    main()
