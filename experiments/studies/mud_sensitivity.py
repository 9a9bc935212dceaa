"""How a gait's speed in mud depends on body mass, and on the assumed mud and belly constants.

    python experiments/studies/mud_sensitivity.py [--gaits fast allround] [--strides 16] [--seed 0]
        [--json results/mud_sensitivity.json]

Each cell walks uniform mud (``grounds.GROUNDS["mud"]``, its bearing capacity F_b scaled by a
factor) with one library gait, a robot whose body mass is scaled by a factor, and the belly
at a given height: 8 strides to settle, then ``--strides`` strides measured (speed [m/s], the
share of substeps with the belly on the mud). The grid: body mass x 0.8 ... 1.3, F_b x 0.8,
1.0, 1.2 (the mud's yield stress, tau_y = 300 Pa, is an assumed value of soft mud), belly
height 0.06, 0.07 (the robot's) and 0.08 m. If the speed's fall with mass moves with F_b and
the belly height as much as with the mass, the knife edge is one of the assumed constants.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import gymnasium as gym  # noqa: E402

import rhex_gym  # noqa: E402,F401
from rhex_gym.results_io import machine, write_json_atomic  # noqa: E402
from rhex_gym.world.grounds import GROUNDS  # noqa: E402
from rhex_gym.world.params import RobotParams  # noqa: E402

MASS = (0.8, 0.9, 1.0, 1.1, 1.2, 1.3)
BEARING = (0.8, 1.0, 1.2)
BELLY = (0.06, 0.07, 0.08)  # [m]
SETTLE = 8  # strides


def cell(gait: str, mass: float, bearing: float, belly: float, strides: int, seed: int) -> dict:
    mud = {**GROUNDS["mud"], "bearing": GROUNDS["mud"]["bearing"] * bearing}
    robot = dataclasses.replace(RobotParams(), body_mass=RobotParams().body_mass * mass,
                                belly_height=belly)
    env = gym.make("rhex_gym:BipedRHex-v2", track=[{"length": 200.0, **mud}], gaits=[gait],
                   robot=robot, stall_time=0.0)
    env.reset(seed=seed)
    x0 = t0 = 0.0
    belly_sum, fell = 0.0, False
    for k in range(SETTLE + strides):
        *_, term, trunc, info = env.step(0)
        if k == SETTLE - 1:
            x0, t0 = info["x"], env.unwrapped.sim.time
        elif k >= SETTLE:
            belly_sum += info["belly_fraction"]
        if term or trunc:
            fell = bool(term)
            break
    measured = k + 1 - SETTLE
    dt = env.unwrapped.sim.time - t0
    return {"gait": gait, "mass": mass, "bearing": bearing, "belly_height": belly,
            "speed": (info["x"] - x0) / dt if measured > 0 and dt > 0 else 0.0,
            "belly_share": belly_sum / max(1, measured), "fell": fell}


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--gaits", nargs="+", default=["fast", "allround"], help="library gaits")
    p.add_argument("--strides", type=int, default=16, help="strides measured per cell")
    p.add_argument("--seed", type=int, default=0, help="seed of the resets")
    p.add_argument("--json", type=Path, default=None, help="write the cells here (JSON)")
    a = p.parse_args(argv)
    if a.strides < 1:
        p.error(f"--strides must be >= 1, got {a.strides}")
    cells = [cell(g, m, b, h, a.strides, a.seed)
             for g in a.gaits for h in BELLY for b in BEARING for m in MASS]
    for g in a.gaits:
        print(f"{g}: speed in mud [m/s] (belly share) against body mass x " +
              " ".join(f"{m:.1f}" for m in MASS))
        for h in BELLY:
            for b in BEARING:
                row = [c for c in cells if (c["gait"], c["belly_height"], c["bearing"]) ==
                       (g, h, b)]
                print(f"  belly {h:.2f} m, F_b x {b:.1f}: " + "  ".join(
                    f"{c['speed']:.2f} ({100 * c['belly_share']:.0f}%)" for c in row))
    out = {"cells": cells, "strides": a.strides, "seed": a.seed, "machine": machine()}
    if a.json:
        write_json_atomic(a.json, out)
    return out


if __name__ == "__main__":
    main()
