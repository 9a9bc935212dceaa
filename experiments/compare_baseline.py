"""This checkout's env speed beside another checkout's (a baseline), measured in one run.

    python experiments/compare_baseline.py --baseline DIR [--runs 5] [--seed 0] [--json OUT]

``DIR`` is another checkout of this repository (``git worktree add /tmp/old <commit>``); both
are run by this interpreter, each in its own process with its own tree first on the path, one
after the other within each run, so that machine noise hits both alike. Per run, three
figures from each tree's vector benchmark (``experiments/benchmark_vector_env.py``, in older
trees ``experiments/_vector_bench.py``): the vector env at N = 1 on Table I and at N = 512
on the mixed track (robot-s per wall-s), and the single env (simulated s per wall s at ``step()``,
the mixed track's grounds in turn). Prints the median of each figure and
the median of the per-run ratios (this / baseline).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rhex_gym.results_io import write_json_atomic  # noqa: E402

FIGURES = {"vector_n1_table1": "vector_rate(1, 'table1', {seed}, steps=60)",
           "vector_n512_mixed": "vector_rate(512, 'mixed', {seed}, steps=4)",
           "single_env_mixed": "single_rate('mixed', {seed}, steps=48)"}


BENCH_MODULES = ("benchmark_vector_env", "_vector_bench")  # this tree's name, older trees'


def bench_module(tree: Path) -> str | None:
    """The vector benchmark's module in the checkout ``tree``, None if it has none."""
    return next((m for m in BENCH_MODULES if (tree / "experiments" / f"{m}.py").is_file()), None)


def measure(tree: Path, seed: int) -> dict[str, float]:
    """The figures of the checkout ``tree``, in a fresh process."""
    calls = ", ".join(f"{k!r}: {v.format(seed=seed)}" for k, v in FIGURES.items())
    code = (f"import json\nfrom experiments.{bench_module(tree)} import single_rate, vector_rate\n"
            f"print(json.dumps({{{calls}}}))")
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run([sys.executable, "-c", code], cwd=tree, env=env, check=True,
                         capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--baseline", type=Path, required=True, help="another checkout to compare")
    p.add_argument("--runs", type=int, default=5, help="runs (medians reported)")
    p.add_argument("--seed", type=int, default=0, help="seed of the resets")
    p.add_argument("--json", type=Path, default=None, help="write the figures here (JSON)")
    a = p.parse_args(argv)
    if bench_module(a.baseline) is None:
        p.error(f"--baseline: {a.baseline} is not a checkout of this repository "
                f"(no experiments/{BENCH_MODULES[0]}.py or {BENCH_MODULES[1]}.py)")
    if a.runs < 1:
        p.error(f"--runs must be >= 1, got {a.runs}")
    runs = []
    for r in range(a.runs):
        base = measure(a.baseline.resolve(), a.seed + r)
        this = measure(ROOT, a.seed + r)
        runs.append({"baseline": base, "this": this})
        print(f"run {r + 1}: " + ", ".join(f"{k} {this[k] / base[k]:.1f}x" for k in FIGURES),
              flush=True)
    med = statistics.median
    def commit(tree: Path) -> str:
        done = subprocess.run(["git", "-C", str(tree), "rev-parse", "HEAD"], capture_output=True,
                              text=True, check=False)
        return done.stdout.strip() or "unknown"

    out = {"runs": runs, "baseline_commit": commit(a.baseline), "this_commit": commit(ROOT),
           "summary": {
        k: {"baseline": med(x["baseline"][k] for x in runs),
            "this": med(x["this"][k] for x in runs),
            "ratio": med(x["this"][k] / x["baseline"][k] for x in runs)} for k in FIGURES}}
    for k, v in out["summary"].items():
        print(f"{k}: baseline {v['baseline']:.0f}, this {v['this']:.0f} "
              f"(median of {a.runs}); ratio per run, median: {v['ratio']:.1f}x")
    if a.json:
        write_json_atomic(a.json, out)
    return out


if __name__ == "__main__":
    main()
