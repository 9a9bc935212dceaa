"""Fuzz the native vector env: random tracks over every field, random actions, many episodes.

    python experiments/fuzz_vector_env.py [--episodes 1000] [--num-envs 16] [--seed 0]
        [--json OUT]

Each batch is one vector env whose sub-envs have their own random track (firm, slippery,
granular and viscoplastic segments, every field drawn over its valid range, viscosity up to
the substep's limit) and play random discrete or continuous actions; every other batch has
robots that vary (``robot_variation``: each default field's range widened by a random factor
up to 1.5, the tracks cut to the limits of its lightest foot), two in three a random sensor
model (``sensor``); episodes are cut at
``--max-steps`` strides. Counts episodes, exceptions (there must be none), non-finite
observations or rewards (none), non-finite states not flagged in ``info["diverged"]``
(none), divergences and terminations.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rhex_gym.physics.dynamics import max_stable_stiffness  # noqa: E402
from rhex_gym.results_io import machine, write_json_atomic  # noqa: E402
from rhex_gym.vector_env import BipedRHexVectorEnv  # noqa: E402
from rhex_gym.world.params import RobotParams  # noqa: E402
from rhex_gym.world.track import DEFAULT_GROUND_DAMPING, RIGID_STIFFNESS  # noqa: E402
from rhex_gym.world.variation import DEFAULT_VARIATION, stiffest_case  # noqa: E402


def random_segment(rng: np.random.Generator) -> dict:
    """One segment with every field drawn over its valid range (as tests/test_env_fuzz.py)."""
    seg = {"length": float(rng.uniform(0.3, 4.0)),
           "stiffness": float(np.exp(rng.uniform(np.log(2000.0),
                                                 np.log(0.45 * RIGID_STIFFNESS))))}
    if rng.random() < 0.5:
        seg["damping"] = float(rng.uniform(0.0, 400.0))
    if rng.random() < 0.4:
        seg["friction"] = float(rng.uniform(0.0 if rng.random() < 0.5 else 0.05, 2.0))
    if rng.random() < 0.5:  # penetrable
        seg["bearing"] = float(np.exp(rng.uniform(np.log(0.01), np.log(40.0))))
        for name, hi in (("hardening", 3000.0), ("drag_hardening", 500.0),
                         ("viscosity", 50.0)):
            if rng.random() < 0.7:
                seg[name] = float(rng.uniform(0.0, hi))
    elif seg.get("friction") == 0.0:
        seg["friction"] = 0.05
    return seg


def random_variation(rng: np.random.Generator, batch: int) -> dict | None:
    """Every other batch: the default ranges, each widened about 1 by a factor in [1, 1.5]."""
    if batch % 2:
        return None
    out = {}
    for name, (lo, hi) in DEFAULT_VARIATION.items():
        w = float(rng.uniform(1.0, 1.5))
        out[name] = (1.0 - w * (1.0 - lo), 1.0 + w * (hi - 1.0))
    return out


def within_limits(seg: dict, robot: RobotParams, dt: float = 0.0005) -> dict:
    """``seg`` with its stiffness and viscosity cut to 99% of the stable limits for ``robot``
    (``sim.check_stiffness``): the limits of the lightest foot a variation can draw."""
    out = dict(seg)
    limit = max_stable_stiffness(out.get("damping", DEFAULT_GROUND_DAMPING), robot, dt)
    out["stiffness"] = min(out["stiffness"], 0.99 * limit)
    if "viscosity" in out:
        out["viscosity"] = min(out["viscosity"], 0.99 * 0.5 * robot.foot_mass / dt)
    return out


def random_sensor(rng: np.random.Generator, batch: int) -> dict | None:
    """Two batches in three: a sensor model, each field drawn up to 4x its default."""
    if batch % 3 == 0:
        return None
    return {"angle_noise": float(rng.uniform(0.0, 2e-3)),
            "speed_noise": float(rng.uniform(0.0, 1.0)),
            "counts_per_rev": int(rng.choice([0, 4096, 16384, 65536])),
            "offset": float(rng.uniform(0.0, 0.04))}


def random_track_spec(rng: np.random.Generator, robot: RobotParams) -> list[dict]:
    return [within_limits(random_segment(rng), robot) for _ in range(int(rng.integers(1, 6)))]


def fuzz(episodes: int, num_envs: int, seed: int, max_steps: int = 8) -> dict:
    rng = np.random.default_rng(seed)
    counts = {"episodes": 0, "steps": 0, "exceptions": 0, "non_finite": 0,
              "unflagged_non_finite_state": 0, "diverged": 0,
              "terminated": 0, "truncated": 0, "batches": 0}
    errors: list[str] = []
    engines: set[str] = set()  # which engine ran ("kernel" or "reference")
    while counts["episodes"] < episodes:
        mode = "continuous" if counts["batches"] % 2 else "discrete"
        variation = random_variation(rng, counts["batches"])
        worst = stiffest_case(RobotParams(), variation or {})
        tracks = [random_track_spec(rng, worst) for _ in range(num_envs)]
        counts["batches"] += 1
        try:
            env = BipedRHexVectorEnv(num_envs=num_envs, tracks=tracks, action_mode=mode,
                                     max_episode_steps=max_steps, robot_variation=variation,
                                     sensor=random_sensor(rng, counts["batches"]))
            engines.add(env.engine)
            obs, _ = env.reset(seed=int(rng.integers(2**31)))
            env.action_space.seed(int(rng.integers(2**31)))
            target = counts["episodes"] + 2 * num_envs  # about two episodes per sub-env
            while counts["episodes"] < min(target, episodes):
                obs, rew, term, trunc, info = env.step(env.action_space.sample())
                counts["steps"] += 1
                if not (np.isfinite(obs).all() and np.isfinite(rew).all()):
                    counts["non_finite"] += 1
                counts["diverged"] += int(np.count_nonzero(info["diverged"]))
                # a sub-env whose state is not finite must say so (it is reset next step)
                bad = ~np.isfinite(env.vsim.state()).all(axis=(0, 2))
                counts["unflagged_non_finite_state"] += int(np.count_nonzero(
                    bad & ~info["diverged"]))
                counts["terminated"] += int(np.count_nonzero(term))
                counts["truncated"] += int(np.count_nonzero(trunc))
                counts["episodes"] += int(np.count_nonzero(term | trunc))
            env.close()
        except Exception as e:  # noqa: BLE001 - counted and reported: there must be none
            counts["exceptions"] += 1
            errors.append(f"{type(e).__name__}: {e}")
            counts["episodes"] += num_envs
    return {**counts, "engine": sorted(engines), "errors": errors[:10]}


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--episodes", type=int, default=1000, help="episodes to play")
    p.add_argument("--num-envs", type=int, default=16, help="sub-envs per batch")
    p.add_argument("--max-steps", type=int, default=8, help="strides per episode")
    p.add_argument("--seed", type=int, default=0, help="seed of the tracks and actions")
    p.add_argument("--json", type=Path, default=None, help="write the counts here (JSON)")
    a = p.parse_args(argv)
    if a.episodes < 1 or a.num_envs < 1 or a.max_steps < 1:
        p.error("--episodes, --num-envs and --max-steps must be >= 1")
    t0 = time.perf_counter()
    out = fuzz(a.episodes, a.num_envs, a.seed, a.max_steps)
    out.update({"num_envs": a.num_envs, "max_steps": a.max_steps, "seed": a.seed,
                "wall_s": time.perf_counter() - t0, "machine": machine()})
    print(f"{out['episodes']} episodes in {out['batches']} batches of {a.num_envs} sub-envs, "
          f"{out['steps']} vector steps: {out['exceptions']} exceptions, {out['non_finite']} "
          f"non-finite observations or rewards, {out['unflagged_non_finite_state']} unflagged "
          f"non-finite states, {out['diverged']} divergences, "
          f"{out['terminated']} terminations, {out['truncated']} truncations "
          f"({out['wall_s']:.0f} s)")
    for e in out["errors"]:
        print("  ", e)
    if a.json:
        write_json_atomic(a.json, out)
    return out


if __name__ == "__main__":
    main()
