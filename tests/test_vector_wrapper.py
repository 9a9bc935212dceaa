"""The vector env's label wrapper gives each sub-env the label the single-env wrapper gives."""

import gymnasium as gym
import numpy as np
import pytest

import rhex_gym  # noqa: F401
from wrappers import TerrainLabelObservation
from wrappers.gym.vector_observation import VectorTerrainLabelObservation, label_wrapper_for

ENV_ID = "rhex_gym:BipedRHex-v2"


@pytest.mark.parametrize(("mode", "autoreset"), [("static", "next_step"), ("dynamic", "next_step"),
                                                 ("static", "same_step")])
def test_vector_labels_equal_single_env_labels(mode, autoreset):
    n, strides = 3, 14
    kw = {"track": [{"length": 2.5, "stiffness": 30000.0}, {"length": 3.0, "stiffness": 5000.0}]}
    venv = VectorTerrainLabelObservation(
        gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point",
                     max_episode_steps=9, autoreset_mode=autoreset, **kw), mode=mode)
    singles = [TerrainLabelObservation(gym.make(ENV_ID, max_episode_steps=9, **kw), mode=mode)
               for _ in range(n)]
    vobs, _ = venv.reset(seed=1)
    sobs = np.array([e.reset(seed=1 + i)[0] for i, e in enumerate(singles)])
    np.testing.assert_allclose(vobs, sobs, rtol=1e-6, atol=1e-6)
    assert venv.single_observation_space == singles[0].observation_space
    pending = np.zeros(n, bool)
    labels = 0
    for k in range(strides):
        act = np.array([1, 1, 0]) if k < 6 else np.array([1, 0, 0])
        vobs, _, vterm, vtrunc, vinfo = venv.step(act)
        for i, e in enumerate(singles):
            if pending[i]:
                o, _ = e.reset()
            else:
                o, _, te, tr, info = e.step(act[i])
                held = info["terrain_label"]["held_label"]
                assert vinfo["terrain_label"]["held_label"][i] == held
                assert vinfo["terrain_label"]["steady"][i] == info["terrain_label"]["steady"]
                labels += info["terrain_label"]["held_label"] >= 0
                if autoreset == "same_step" and (te or tr):
                    np.testing.assert_allclose(vinfo["final_obs"][i], o, rtol=1e-5, atol=1e-5)
                    o, _ = e.reset()
            np.testing.assert_allclose(vobs[i], o, rtol=1e-5, atol=1e-5)
        pending = (vterm | vtrunc) if autoreset == "next_step" else np.zeros(n, bool)
    assert labels > 5  # the comparison covered labelled strides


def test_same_step_final_obs_carries_the_label():
    env = VectorTerrainLabelObservation(gym.make_vec(
        ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", autoreset_mode="same_step",
        max_episode_steps=3))
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        obs, _, term, trunc, info = env.step(np.array([1, 1]))
    assert trunc.all() and info["_final_obs"].all()
    assert info["final_obs"][0].shape == env.single_observation_space.shape
    # the new episodes start with an empty label (all zeros one-hot, not steady)
    assert obs[:, -14:-6].sum() == 0 and (obs[:, -6] == 0).all()


def test_wrapper_choice_and_clear_errors():
    venv = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point")
    assert isinstance(label_wrapper_for(venv), VectorTerrainLabelObservation)
    assert isinstance(label_wrapper_for(gym.make(ENV_ID)), TerrainLabelObservation)
    sync = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="sync")
    with pytest.raises(TypeError, match="native BipedRHex vector env"):
        VectorTerrainLabelObservation(sync)
    with pytest.raises(ValueError, match="mode"):
        VectorTerrainLabelObservation(venv, mode="psychic")


@pytest.mark.parametrize("autoreset", ["next_step", "same_step"])
def test_vector_history_equals_frame_stack_of_single_envs(autoreset):
    from gymnasium.wrappers import FlattenObservation, FrameStackObservation

    from wrappers.gym.vector_history import VectorHistoryObservation

    n, kw = 2, {"track": [{"length": 1.2, "stiffness": 30000.0}]}
    venv = VectorHistoryObservation(gym.make_vec(
        ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", autoreset_mode=autoreset,
        max_episode_steps=4, **kw), 3)
    singles = [FlattenObservation(FrameStackObservation(gym.make(ENV_ID, max_episode_steps=4,
                                                                 **kw), 3)) for _ in range(n)]
    vobs, _ = venv.reset(seed=2)
    np.testing.assert_allclose(vobs, [e.reset(seed=2 + i)[0] for i, e in enumerate(singles)],
                               rtol=1e-6, atol=1e-6)
    pending = np.zeros(n, bool)
    ends = 0
    for _ in range(9):
        vobs, _, term, trunc, info = venv.step(np.array([1, 0]))
        for i, e in enumerate(singles):
            if pending[i]:
                o, _ = e.reset()
            else:
                o, _, te, tr, _ = e.step([1, 0][i])
                if te or tr:
                    ends += 1
                    if autoreset == "same_step":
                        np.testing.assert_allclose(info["final_obs"][i], o, rtol=1e-6,
                                                   atol=1e-6)
                        o, _ = e.reset()
            np.testing.assert_allclose(vobs[i], o, rtol=1e-6, atol=1e-6)
        pending = (term | trunc) if autoreset == "next_step" else np.zeros(n, bool)
    assert ends >= 2


@pytest.mark.parametrize(("n", "action_mode"), [(1, "discrete"), (3, "discrete"),
                                                (1, "continuous"), (2, "continuous")])
def test_every_label_key_equals_the_single_wrappers(n, action_mode):
    """Every key of info["terrain_label"], its dtype, and the blanks of a sub-env that reset
    (NEXT_STEP: it did not stride), at N = 1 (one stride a step) and above."""
    from wrappers.gym.observation import LABEL_INFO

    kw = {"track": "mixed", "max_episode_steps": 5}
    if action_mode == "continuous":
        kw["action_mode"] = "continuous"
    venv = VectorTerrainLabelObservation(gym.make_vec(
        ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kw))
    singles = [TerrainLabelObservation(gym.make(ENV_ID, **kw)) for _ in range(n)]
    venv.reset(seed=5)
    for i, e in enumerate(singles):
        e.reset(seed=5 + i)
    rng = np.random.default_rng(1)
    pending, blanks = np.zeros(n, bool), 0
    for _ in range(12):
        act = rng.uniform(-1, 1, (n, 4)).astype(np.float32) if action_mode == "continuous" \
            else rng.integers(0, 3, n)
        vobs, _, term, trunc, vinfo = venv.step(act)
        lab = vinfo["terrain_label"]
        keys = [*LABEL_INFO, "name"] + (["source"] if venv.clock_labels is not None else [])
        assert sorted(lab) == sorted(keys)
        assert lab["d"].dtype == lab["margin"].dtype == lab["estimate"].dtype == np.float64
        assert lab["held_label"].dtype == lab["stride_label"].dtype == np.int64
        assert lab["steady"].dtype == lab["unknown"].dtype == lab["extrapolated"].dtype == bool
        assert lab["name"].dtype.kind == "U"
        for i, e in enumerate(singles):
            if pending[i]:
                o, _ = e.reset()
                blanks += 1
                assert not vinfo["_terrain_label"][i]
                assert (lab["held_label"][i], lab["stride_label"][i], lab["name"][i],
                        lab["d"][i], bool(lab["steady"][i])) == (-1, -1, "", 0.0, False)
            else:
                o, *_, info = e.step(act[i] if action_mode == "continuous" else int(act[i]))
                assert vinfo["_terrain_label"][i]
                for k in keys:
                    want, got = info["terrain_label"][k], lab[k][i]
                    assert got == want or (np.isnan(got) and np.isnan(want)), (k, got, want)
            np.testing.assert_allclose(vobs[i], o, rtol=1e-5, atol=1e-5)
        pending = term | trunc
    assert blanks >= n  # every sub-env reset at least once
