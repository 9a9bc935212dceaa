"""Walk one episode over a track with a fixed gait and print per segment: strides, speed,
cost of transport and reward.

    python experiments/walk_track.py [--track table1|FILE.toml|uniform:K] [--gait default]
                                     [--seed 0] [--json OUT]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import rhex_gym  # noqa: E402,F401
from experiments._common import machine, write_json_atomic  # noqa: E402
from rhex_gym.gaits import GAIT_LIBRARY  # noqa: E402
from rhex_gym.params import GRAVITY  # noqa: E402


def walk(track: str, gait: str, seed: int) -> dict:
    env = gym.make("rhex_gym:BipedRHex-v1", track=track, gaits=[gait])
    env.reset(seed=seed)
    robot = env.unwrapped.robot
    rows: dict[int, dict] = {}
    t0 = time.perf_counter()
    n, info, term = 0, {}, False
    while True:
        x0 = env.unwrapped.sim.body_x()
        _, rew, term, trunc, info = env.step(0)
        n += 1
        seg = env.unwrapped.track.segment_index(x0)
        r = rows.setdefault(seg, {"segment": seg, "stiffness": info["terrain"]["stiffness"],
                                  "strides": 0, "distance": 0.0, "time": 0.0, "energy": 0.0,
                                  "reward": 0.0})
        r["strides"] += 1
        r["distance"] += info["x"] - x0
        r["time"] += info["gait"]["period"]
        r["energy"] += info["energy"]
        r["reward"] += rew
        if term or trunc:
            break
    wall = time.perf_counter() - t0
    weight = robot.total_mass * GRAVITY
    for r in rows.values():
        r["speed"] = r["distance"] / r["time"]
        r["cost_of_transport"] = r["energy"] / (weight * r["distance"])
    return {"track": track, "gait": gait, "seed": seed, "strides": n, "x": info["x"],
            "fell": bool(info.get("fell")), "terminated": bool(term), "wall_s": wall,
            "segments": [rows[k] for k in sorted(rows)], "machine": machine()}


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--track", default="table1",
                   help="track to walk: a preset (table1, mixed, ...), uniform:K or FILE.toml")
    p.add_argument("--gait", default="default", choices=sorted(GAIT_LIBRARY),
                   help="library gait to walk with")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the reset (and of the track, if random)")
    p.add_argument("--json", type=Path, default=None,
                   help="write the per-segment results here (JSON)")
    a = p.parse_args(argv)
    out = walk(a.track, a.gait, a.seed)
    print(f"track {a.track}, gait {a.gait!r}: {out['strides']} strides to x = {out['x']:.2f} m"
          f"{' (FELL)' if out['fell'] else ''}, {out['wall_s']:.2f} s wall")
    print(" seg  k_g [N/m]  strides  speed [m/s]  CoT [-]  reward")
    for r in out["segments"]:
        print(f"{r['segment']:>4}  {r['stiffness']:>9.0f}  {r['strides']:>7}  {r['speed']:>11.3f}"
              f"  {r['cost_of_transport']:>7.2f}  {r['reward']:>6.2f}")
    speeds = [r["speed"] for r in out["segments"]]
    print(f"mean speed {np.mean(speeds):.3f} m/s")
    if a.json:
        write_json_atomic(a.json, out)
    return out


if __name__ == "__main__":
    main()
