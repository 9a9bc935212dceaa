"""Worker processes of native vector envs, seen as one vector env."""

from functools import partial

import gymnasium as gym
import numpy as np
import pytest

import rhex_gym  # noqa: F401
from rhex_gym.process_vector_env import ProcessVectorEnv

ENV_ID = "rhex_gym:BipedRHex-v2"
KW = {"track": [{"length": 2.0, "stiffness": 20000.0}], "max_episode_steps": 4}


def native(n, **kw):
    return gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kw)


def test_two_workers_equal_one_vector_env_of_all():
    procs = ProcessVectorEnv([partial(native, 2, **KW), partial(native, 1, **KW)])
    one = native(3, **KW)
    try:
        assert procs.num_envs == 3
        assert procs.single_observation_space == one.single_observation_space
        po, pinfo = procs.reset(seed=5)
        oo, oinfo = one.reset(seed=5)
        np.testing.assert_array_equal(po, oo)
        ends = 0
        for k in range(6):
            act = np.array([k % 9, 1, 2])
            p = procs.step(act)
            o = one.step(act)
            np.testing.assert_array_equal(p[0], o[0])
            np.testing.assert_array_equal(p[1], o[1])
            np.testing.assert_array_equal(p[2], o[2])
            np.testing.assert_array_equal(p[3], o[3])
            np.testing.assert_array_equal(p[4]["x"], o[4]["x"])
            assert p[4]["gait"]["index"].tolist() == o[4]["gait"]["index"].tolist()
            ends += int((p[2] | p[3]).sum())
        assert ends >= 3  # autoreset happened inside the workers
        # a masked reset reaches only the workers holding masked sub-envs
        mask = np.array([False, False, True])
        po, pinfo = procs.reset(options={"reset_mask": mask})
        oo, _ = one.reset(options={"reset_mask": mask})
        np.testing.assert_array_equal(po, oo)
        assert pinfo["_x"].tolist() == [False, False, True]
    finally:
        procs.close()


def test_worker_errors_reach_the_parent():
    procs = ProcessVectorEnv([partial(native, 2)])
    try:
        procs.reset(seed=0)
        with pytest.raises(RuntimeError, match="sub-env 1"):
            procs.step(np.array([0, 99]))
    finally:
        procs.close()


def test_a_robot_per_sub_env_goes_to_the_worker_that_holds_it():
    procs = ProcessVectorEnv([partial(native, 2), partial(native, 1)])
    try:
        _, info = procs.reset(seed=0, options={"robot": [None, {"body_mass": 3.0}, None]})
        assert info["robot"]["body_mass"].tolist() == [2.5, 3.0, 2.5]
    finally:
        procs.close()
