"""Every library gait reaches a steady period-1 gait on every Table I ground and near-rigid
ground, with one touchdown per leg per stride."""

import numpy as np
import pytest

from rhex_gym.gaits import GAIT_LIBRARY
from rhex_gym.params import RobotParams
from rhex_gym.track import RIGID_DAMPING, RIGID_STIFFNESS, TABLE1_STIFFNESS, uniform_track
from tests.physics_helpers import run_strides
from wrappers.markers import poincare_distance

GROUNDS = [(k, {}) for k in TABLE1_STIFFNESS] + [(RIGID_STIFFNESS, {"damping": RIGID_DAMPING})]


@pytest.mark.parametrize("name", list(GAIT_LIBRARY))
def test_library_clock_is_one_the_motors_can_follow(name):
    gait = GAIT_LIBRARY[name]
    assert max(gait.stance_rate, gait.recirculation_rate) < RobotParams().no_load_speed, name


@pytest.mark.parametrize("name", list(GAIT_LIBRARY))
def test_library_gait_is_stable_on_firm_grounds(name):
    gait = GAIT_LIBRARY[name]
    for stiffness, extra in GROUNDS:
        _, strides = run_strides(uniform_track(stiffness, **extra), 30, gait)
        assert len(strides) == 30, f"{name} fell on {stiffness}"
        p = [s[2] for s in strides]
        d = np.array([poincare_distance(a, b) for a, b in zip(p[1:], p[:-1], strict=True)])
        assert np.all(d[12:] < 0.01), f"{name} on {stiffness}: d = {d[12:].max():.3g}"
        assert all(r.touchdowns == (1, 1) for r, _, _ in strides[5:]), (name, stiffness)
