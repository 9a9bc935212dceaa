"""Steady-state runs of the bare simulator, shared by the physics tests."""

from __future__ import annotations

import numpy as np

from rhex_gym.physics.sim import BipedSim
from rhex_gym.world.gaits import GAIT_LIBRARY
from rhex_gym.world.params import RobotParams, SimParams
from rhex_gym.world.track import Track, uniform_track
from wrappers.core.markers import stride_marker

DEFAULT = GAIT_LIBRARY["default"]


def run_strides(track: Track, n: int, gait=DEFAULT, dt: float = 0.0005):
    """(sim, list of (record, trace, poincare)) for n strides of one gait."""
    sim = BipedSim(RobotParams(), SimParams(dt=dt), track, gait)
    out = []
    for _ in range(n):
        rec = sim.run_stride(gait)
        trace = sim.stride_trace(rec)
        out.append((rec, trace, sim.poincare_sample(trace)))
        if rec.log.fell or rec.log.diverged:
            break
    return sim, out


def steady(stiffness: float, dt: float = 0.0005, settle: int = 15, average: int = 5,
           gait=DEFAULT, **segment):
    """(mean speed [m/s], mean marker (K, 4)) over ``average`` strides after ``settle``."""
    _, strides = run_strides(uniform_track(stiffness, **segment), settle + average, gait, dt)
    tail = strides[settle:]
    x0 = strides[settle - 1][0].x_end
    speed = (tail[-1][0].x_end - x0) / (len(tail) * gait.period)
    return speed, np.mean([stride_marker(t) for _, t, _ in tail], axis=0)
