"""Both matchers at several sensor-noise levels, side by side (static mode).

    python experiments/studies/noise_study.py [--track table1] [--noise 0 0.002 0.005]
                                      [--repeats 3] [--seed 0] [--json OUT]

The track is walked once; each (matcher, noise) pair classifies the same strides with
``--repeats`` independent noise draws (mean reported).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import numpy as np  # noqa: E402

from experiments.benchmark_classifier import DEFAULT_TABLE, classify, walk  # noqa: E402
from rhex_gym.results_io import machine, repo_relative, write_json_atomic  # noqa: E402
from rhex_gym.world.track import resolve_track  # noqa: E402
from wrappers.core.table import MarkerTable  # noqa: E402

KEYS = ("steady_accuracy", "accuracy_with_gap_fill", "causal_accuracy", "stiffness_mae_rel")


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--track", default="table1",
                   help="track to walk once: a preset (table1, mixed, ...), uniform:K or "
                        "FILE.toml")
    p.add_argument("--noise", type=float, nargs="+", default=[0.0, 0.002, 0.005],
                   help="hip-angle noise levels SIGMA to compare [rad]")
    p.add_argument("--repeats", type=int, default=3,
                   help="noise draws per (matcher, SIGMA > 0), averaged")
    p.add_argument("--table", type=Path, default=DEFAULT_TABLE, help="marker table (.npz)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the walk's reset; noise draw r uses seed + r")
    p.add_argument("--json", type=Path, default=None, help="write the rows here (JSON)")
    a = p.parse_args(argv)
    if any(not np.isfinite(s) or s < 0 for s in a.noise) or a.repeats < 1:
        p.error("--noise values must be >= 0 and --repeats >= 1")
    table = MarkerTable.load(a.table)
    walked = walk(resolve_track(a.track), a.seed)
    rows = []
    for sigma in a.noise:
        for matcher in ("template", "learned"):
            reps = [classify(walked, table, "static", matcher, sigma, a.seed + r)["summary"]
                    for r in range(a.repeats if sigma > 0 else 1)]
            rows.append({"noise": sigma, "matcher": matcher,
                         **{k: float(np.mean([r[k] for r in reps])) for k in KEYS},
                         "steady_fraction": float(np.mean([r["n_steady"] / r["n_strides"]
                                                           for r in reps]))})
    print(f"track {a.track}, static mode, {walked['truth'].size} strides, "
          f"mean of {a.repeats} noise draws")
    print("  sigma [rad]  matcher   steady-correct  gap-filled  causal  steady/all  k error")
    for r in rows:
        print(f"  {r['noise']:>11.3f}  {r['matcher']:<8}  {100 * r['steady_accuracy']:>13.1f}%"
              f"  {100 * r['accuracy_with_gap_fill']:>9.1f}%  {100 * r['causal_accuracy']:>5.1f}%"
              f"  {100 * r['steady_fraction']:>9.1f}%  {100 * r['stiffness_mae_rel']:>6.1f}%")
    out = {"rows": rows, "config": {k: repo_relative(v) if isinstance(v, Path) else str(v)
                                            for k, v in vars(a).items()},
           "machine": machine()}
    if a.json:
        write_json_atomic(a.json, out)
    return out


if __name__ == "__main__":
    main()
