"""The whole gait-adaptation study: every arm x seed trained, then evaluated; resumable.

    python experiments/rl_study.py [--timesteps 131072] [--seeds 0 1 2] [--arms ...]
        [--jobs 2] [--runs runs] [--tracks 12] [--eval-seed 100000]
        [--json results/rl_eval.json] [--plot results/rl_eval.png]

Runs ``train_sb3.py --resume`` for each (arm, seed) into ``RUNS/<arm>-s<seed>`` with ``--jobs``
runs at a time (one torch thread each, so two runs share two cores), seed-major so that an
interrupted study has every arm at the same number of seeds. A run whose ``model.zip`` already
has the requested timesteps is skipped; an interrupted one resumes from its checkpoint, so
running the same command again continues the study. Each run's output goes to
``RUNS/<arm>-s<seed>/train.log``; its summary (timesteps, wall time, env strides per second)
is copied to ``results/rl_runs/``. Then ``evaluate_policies.py`` evaluates all runs.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from experiments.arms import ARMS  # noqa: E402
from experiments.train_sb3 import check_run  # noqa: E402

RUN_SUMMARIES = ROOT / "results" / "rl_runs"


def finished(out: Path, timesteps: int) -> bool:
    summary = out / "train_summary.json"
    if not ((out / "model.zip").exists() and summary.exists()):
        return False
    done = json.loads(summary.read_text())
    # PPO ends on a whole rollout, so a run may end a little past the budget
    return done.get("timesteps", 0) >= timesteps


def train_one(arm: str, seed: int, timesteps: int, runs: Path) -> tuple[str, int]:
    """Train (or resume, or skip) one run in a subprocess; returns (run name, exit code)."""
    out = runs / f"{arm}-s{seed}"
    if finished(out, timesteps):
        return out.name, 0
    out.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, str(ROOT / "experiments" / "train_sb3.py"), "--arm", arm,
           "--timesteps", str(timesteps), "--seed", str(seed), "--out", str(out),
           "--resume", "--no-progress"]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    with (out / "train.log").open("a") as log:
        code = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, env=env).returncode
    if code == 0:
        RUN_SUMMARIES.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(out / "train_summary.json", RUN_SUMMARIES / f"{out.name}.json")
    return out.name, code


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--timesteps", type=int, default=131072, help="env steps per run")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2],
                   help="training seeds (one run per arm and seed)")
    p.add_argument("--arms", nargs="+", default=list(ARMS), choices=ARMS,
                   help="arms to train (from experiments/arms.py)")
    p.add_argument("--jobs", type=int, default=2, help="runs at a time")
    p.add_argument("--runs", type=Path, default=ROOT / "runs",
                   help="directory of the runs (RUNS/<arm>-s<seed>)")
    p.add_argument("--tracks", type=int, default=12, help="held-out random tracks")
    p.add_argument("--eval-seed", type=int, default=100000,
                   help="seed of the first held-out track (evaluate_policies.py --seed)")
    p.add_argument("--json", type=Path, default=ROOT / "results" / "rl_eval.json",
                   help="write the evaluation here (JSON)")
    p.add_argument("--plot", type=Path, default=ROOT / "results" / "rl_eval.png",
                   help="write the evaluation's bar chart here (.png)")
    a = p.parse_args(argv)
    if a.timesteps < 1 or a.jobs < 1 or a.tracks < 1:
        p.error(f"--timesteps, --jobs and --tracks must be >= 1, got {a.timesteps}, {a.jobs}, "
                f"{a.tracks}")
    if min(a.seeds) < 0:
        p.error(f"--seeds must be >= 0, got {a.seeds}")
    # each (arm, seed) once: two trainings must never share a run directory
    jobs = list(dict.fromkeys((arm, seed) for seed in a.seeds for arm in a.arms))
    for arm, seed in jobs:  # a run of another library or preview: neither resumed nor reused
        config = a.runs / f"{arm}-s{seed}" / "config.json"
        if config.exists():
            try:
                check_run(config.parent, json.loads(config.read_text()))
            except ValueError as e:
                p.error(str(e))
    pool = ThreadPoolExecutor(a.jobs)
    try:
        results = list(pool.map(lambda j: train_one(*j, a.timesteps, a.runs), jobs))
    except KeyboardInterrupt:  # start no queued run; the running ones stop with the signal
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown()
    failed = [name for name, code in results if code != 0]
    for name, code in results:
        print(f"  {name}: {'done' if code == 0 else f'FAILED (exit {code}), see train.log'}")
    if failed:
        print(f"{len(failed)} run(s) failed; rerun the same command to resume them")
        return 1
    from experiments.evaluate_policies import main as evaluate

    dirs = [str(a.runs / f"{arm}-s{seed}") for arm, seed in jobs]
    evaluate([*dirs, "--tracks", str(a.tracks), "--seed", str(a.eval_seed),
              "--json", str(a.json), "--plot", str(a.plot)])
    return 0


if __name__ == "__main__":
    sys.exit(main())
