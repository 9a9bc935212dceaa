"""What a clock must do to be a library gait: a steady period-1 limit cycle, with one
touchdown per leg per stride, on every Table I ground and near-rigid ground.

The classifier reads the steady limit cycle (paper Section II: the Poincare sample converges,
Eq. 3, and the marker of Eq. 8 is that cycle's). A clock whose feet bounce on firm ground (two
touchdowns per leg) or that never settles to period 1 gives no such cycle there, so a policy
playing it on a ground it misreads would lose its label too. ``tests/test_gaits.py`` holds
every library gait to this; ``experiments/studies/gait_search.py --admit`` applies it to the search.
"""

from __future__ import annotations

import numpy as np

from .physics.sim import BipedSim
from .world.gait import Gait
from .world.params import RobotParams, SimParams
from .world.track import RIGID_DAMPING, RIGID_STIFFNESS, TABLE1_STIFFNESS, uniform_track

# (stiffness [N/m], extra segment fields): the five Table I grounds and near-rigid ground
ADMISSION_GROUNDS = tuple((k, {}) for k in TABLE1_STIFFNESS) + (
    (RIGID_STIFFNESS, {"damping": RIGID_DAMPING}),)
STRIDES = 30  # walked on each ground, from the clock's reset state
SETTLED = 12  # strides after which d (Eq. 3) must stay below THRESHOLD
THRESHOLD = 0.01  # on d, as the steady test (paper Section IV-B; wrappers.core.poincare)
SINGLE_TOUCHDOWN_FROM = 5  # strides after which each leg touches down once per stride


def admission(gait: Gait, robot: RobotParams | None = None, dt: float = 0.0005) -> str:
    """"ok" when ``gait`` is fit for the library (module docstring), else the first reason it
    is not, naming the ground: "fell on 30000 N/m", "not steady on ...: d = ...",
    "touchdowns (2, 2) on ..."."""
    robot = RobotParams() if robot is None else robot
    for stiffness, extra in ADMISSION_GROUNDS:
        sim = BipedSim(robot, SimParams(dt=dt), uniform_track(stiffness, **extra), gait)
        samples, touchdowns = [], []
        for _ in range(STRIDES):
            rec = sim.run_stride(gait)
            if rec.log.fell or rec.log.diverged:
                return f"fell on {stiffness:g} N/m"
            samples.append(np.asarray(sim.poincare_sample(sim.stride_trace(rec)), np.float64))
            touchdowns.append(tuple(rec.touchdowns))
        d = np.linalg.norm(np.diff(np.array(samples), axis=0), axis=1)  # Eq. 3
        if not np.all(d[SETTLED:] < THRESHOLD):
            return f"not steady on {stiffness:g} N/m: d = {d[SETTLED:].max():.3g}"
        bounced = [t for t in touchdowns[SINGLE_TOUCHDOWN_FROM:] if t != (1, 1)]
        if bounced:
            return f"touchdowns {bounced[0]} on {stiffness:g} N/m"
    return "ok"
