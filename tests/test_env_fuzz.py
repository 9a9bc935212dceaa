"""Property test: any valid track and any actions give finite observations and rewards."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from experiments.fuzz_vector_env import within_limits
from rhex_gym.env import BipedRHexEnv
from rhex_gym.world.params import RobotParams
from rhex_gym.world.track import RIGID_STIFFNESS
from rhex_gym.world.variation import DEFAULT_VARIATION, stiffest_case

firm = st.fixed_dictionaries(
    {"length": st.floats(0.3, 12.0), "stiffness": st.floats(2000.0, 0.45 * RIGID_STIFFNESS)},
    optional={"damping": st.floats(0.0, 400.0), "friction": st.floats(0.05, 2.0)},
)
# granular and viscoplastic ground over every field, from far too weak to carry a foot to
# firmer than the library's sand; viscosity up to the substep's stable limit (50 N s/m)
penetrable = st.fixed_dictionaries(
    {"length": st.floats(0.3, 12.0), "stiffness": st.floats(2000.0, 0.45 * RIGID_STIFFNESS),
     "bearing": st.floats(0.01, 40.0)},
    optional={"damping": st.floats(0.0, 400.0), "friction": st.floats(0.0, 2.0),
              "hardening": st.floats(0.0, 3000.0), "drag_hardening": st.floats(0.0, 500.0),
              "viscosity": st.floats(0.0, 50.0)},
)
segment = st.one_of(firm, penetrable)


@settings(max_examples=24, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(segments=st.lists(segment, min_size=1, max_size=5),
       continuous=st.booleans(), varied=st.booleans(), noisy=st.booleans(),
       seed=st.integers(0, 2**16),
       actions=st.lists(st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4),
                        min_size=1, max_size=6))
def test_random_tracks_and_actions_stay_finite(segments, continuous, varied, noisy, seed,
                                               actions):
    if varied:  # the lightest foot of the default variation: the grounds it integrates well
        worst = stiffest_case(RobotParams(), DEFAULT_VARIATION)
        segments = [within_limits(s, worst) for s in segments]
    env = BipedRHexEnv(track=segments, action_mode="continuous" if continuous else "discrete",
                       robot_variation="default" if varied else None,
                       sensor="default" if noisy else None)
    obs, _ = env.reset(seed=seed)
    assert np.all(np.isfinite(obs))
    for a in actions:
        action = np.asarray(a, np.float32) if continuous else int(abs(a[0]) * 8.99)
        obs, rew, term, trunc, info = env.step(action)
        assert np.all(np.isfinite(obs)) and np.isfinite(rew)
        assert env.observation_space.contains(obs)
        if term or trunc:
            break
