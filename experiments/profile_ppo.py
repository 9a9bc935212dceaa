"""Where PPO training's time goes: physics, the env's Python, the label, the learner.

    python experiments/profile_ppo.py [--arms proprio label] [--n-envs 1024] [--n-steps 4]
        [--rollouts 3] [--seed 0] [--json OUT]

Runs ``train_sb3.train`` in one process (``procs=1``, so that the env is in the profiled
process) under cProfile, and splits the wall time of ``learn`` into:

- ``kernel``: the stride kernel's calls (``rhex_run``), the physics;
- ``env_python``: the rest of the vector env's ``step`` (observations, ``info``, resets);
- ``label``: the terrain-label wrapper's work (``wrappers.gym.vector_observation``, its batched
  features and the classifiers);
- ``learner``: PPO's update (``PPO.train``: torch forward, backward, optimiser);
- ``rollout_other``: the rest of the rollout (the policy's forward pass for actions, SB3's
  buffers, the SB3 adapter).

cProfile adds its own cost to every Python call, so the shares are those of a profiled run;
the unprofiled figure is ``train_sb3``'s ``strides_per_s``, which ``make bench`` prints.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rhex_gym.results_io import write_json_atomic  # noqa: E402


def _cumulative(stats: pstats.Stats, match) -> float:
    """Cumulative seconds of the outermost calls of the functions ``match`` accepts."""
    total = 0.0
    for (file, _, name), (_, _, _, cum, callers) in stats.stats.items():
        if match(file, name) and not any(match(f, n) for f, _, n in callers):
            total += cum
    return total


def profile_arm(arm: str, n_envs: int, n_steps: int, rollouts: int, seed: int) -> dict:
    from experiments.train_sb3 import train

    prof = cProfile.Profile()
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        prof.enable()
        summary = train(arm, n_envs * n_steps * rollouts, seed, Path(d) / "run", n_envs=n_envs,
                        progress=False, ppo_kwargs={"n_steps": n_steps, "batch_size": 256},
                        procs=1)
        prof.disable()
        wall = time.perf_counter() - t0
    st = pstats.Stats(prof)
    kernel = _cumulative(st, lambda f, n: "rhex_run" in n)
    env_step = _cumulative(st, lambda f, n: f.endswith("rhex_gym/vector_env.py") and
                           n in ("step", "reset"))
    label = _cumulative(st, lambda f, n: f.endswith("wrappers/gym/vector_observation.py") and
                        n in ("step", "reset", "observation"))
    label -= env_step if label > env_step else 0.0  # the wrapper's step includes the env's
    learner = _cumulative(st, lambda f, n: "stable_baselines3/ppo/ppo.py" in f and n == "train")
    learn = _cumulative(st, lambda f, n: "on_policy_algorithm.py" in f and n == "learn")
    parts = {"kernel": kernel, "env_python": env_step - kernel, "label": max(label, 0.0),
             "learner": learner}
    parts["rollout_other"] = learn - sum(parts.values())
    return {"arm": arm, "profiled_wall_s": wall, "learn_s": learn,
            "shares": {k: v / learn for k, v in parts.items()},
            "seconds": parts, "strides_per_s_profiled": summary["strides_per_s"]}


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--arms", nargs="+", default=["proprio", "label"], help="observation arms")
    p.add_argument("--n-envs", type=int, default=1024, help="sub-envs")
    p.add_argument("--n-steps", type=int, default=4, help="PPO rollout length per sub-env")
    p.add_argument("--rollouts", type=int, default=3, help="PPO rollouts")
    p.add_argument("--seed", type=int, default=0, help="seed")
    p.add_argument("--json", type=Path, default=None, help="write the figures here (JSON)")
    a = p.parse_args(argv)
    if min(a.n_envs, a.n_steps, a.rollouts) < 1:
        p.error("--n-envs, --n-steps and --rollouts must be >= 1")
    out = {"setting": {"n_envs": a.n_envs, "n_steps": a.n_steps, "rollouts": a.rollouts,
                       "procs": 1, "batch_size": 256}, "arms": []}
    for arm in a.arms:
        r = profile_arm(arm, a.n_envs, a.n_steps, a.rollouts, a.seed)
        out["arms"].append(r)
        print(f"{arm}: learn {r['learn_s']:.1f} s (profiled), " + ", ".join(
            f"{k} {100 * v:.0f}%" for k, v in r["shares"].items()), flush=True)
    if a.json:
        write_json_atomic(a.json, out)
    return out


if __name__ == "__main__":
    main()
