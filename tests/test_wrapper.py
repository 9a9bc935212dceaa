"""TerrainLabelObservation: spaces, state, vector envs, SB3, and a stub env with no terrain."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

import rhex_gym  # noqa: F401
from tests.synthetic import make_stride, shape
from tests.test_classifier import synthetic_table
from wrappers import TerrainLabelObservation


class StubEnv(gym.Env):
    """Emits synthetic periodic strides whose pattern follows a hidden level; no terrain, no
    physics, no info["terrain"]."""

    observation_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
    action_space = spaces.Discrete(2)
    provides_stride_trace = True  # an env of one's own opts in

    def __init__(self, levels=(0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 2.0, 2.0, 2.0, 2.0)):
        self.levels = levels

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.i = 0
        self.current = shape(self.levels[0])
        return np.zeros(3, np.float32), {}

    def step(self, action):
        target = shape(self.levels[min(self.i, len(self.levels) - 1)])
        self.current = target + 0.1 * (self.current - target)
        self.i += 1
        return (np.zeros(3, np.float32), 0.0, False, self.i >= len(self.levels),
                {"stride": make_stride(self.current)})


def test_stub_env_without_terrain_static():
    env = TerrainLabelObservation(StubEnv(), table=synthetic_table(), mode="static")
    n = len(synthetic_table().terrain_ids)
    assert env.observation_space.shape == (3 + n + 6,)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs) and not obs[3:3 + n].any()
    labels = []
    for _ in range(10):
        obs, _, _, _, info = env.step(0)
        assert env.observation_space.contains(obs)
        labels.append(int(np.argmax(obs[3:3 + n])) if obs[3:3 + n].any() else -1)
    assert labels[2:5] == [0, 0, 0] and labels[-1] == 2
    assert info["terrain_label"]["steady"]


def test_stub_env_dynamic_mode_and_reset_clears_state():
    from wrappers.core.table import MarkerTable

    env = TerrainLabelObservation(StubEnv(), table=MarkerTable(50), mode="dynamic",
                                  max_terrains=4, dynamic_memory=True)
    assert env.observation_space.shape == (3 + 4 + 6,)
    env.reset(seed=0)
    for _ in range(10):
        obs, *_ = env.step(0)
    assert obs[3:7].sum() == 1.0
    obs, _ = env.reset()
    assert not obs[3:7].any() and obs[7] == 0.0  # no label, not steady after reset
    assert env.classifier.history == []
    assert len(env.classifier.table) >= 1  # memory: what was learned is kept across reset
    fresh = TerrainLabelObservation(StubEnv(), table=MarkerTable(50), mode="dynamic")
    fresh.reset(seed=0)
    for _ in range(10):
        fresh.step(0)
    fresh.reset()
    assert len(fresh.classifier.table) == 0  # default: each walk starts with no table


def test_dict_observation():
    env = TerrainLabelObservation(StubEnv(), table=synthetic_table(), flatten=False)
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"observation", "terrain"} and env.observation_space.contains(obs)


def test_type_and_value_errors():
    class DiscreteObs(StubEnv):
        observation_space = spaces.Discrete(3)

    with pytest.raises(TypeError, match="TerrainLabelObservation"):
        TerrainLabelObservation(DiscreteObs(), table=synthetic_table())
    with pytest.raises(ValueError, match="mode must be"):
        TerrainLabelObservation(StubEnv(), table=synthetic_table(), mode="oracle")
    with pytest.raises(ValueError, match="max_terrains"):
        TerrainLabelObservation(StubEnv(), mode="dynamic", max_terrains=0)


@pytest.mark.parametrize("mode", ["static", "dynamic"])
def test_sb3_check_env_on_wrapped_env(mode):
    import warnings

    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(TerrainLabelObservation(gym.make("rhex_gym:BipedRHex-v2"), mode=mode))
    assert [str(w.message) for w in caught] == []


def test_wrapper_labels_table1_grounds():
    env = TerrainLabelObservation(gym.make("rhex_gym:BipedRHex-v2", track="uniform:10000"))
    env.reset(seed=0)
    for _ in range(8):
        *_, info = env.step(1)  # the default gait
    assert info["terrain_label"]["steady"]
    assert abs(info["terrain_label"]["estimate"] - 10000.0) < 100.0


def test_make_vec_and_sb3_make_vec_env():
    # with wrappers, Gymnasium's own vectorisation (the default is the native vector env)
    envs = gym.make_vec("rhex_gym:BipedRHex-v2", num_envs=2, vectorization_mode="sync",
                        wrappers=[TerrainLabelObservation])
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (2, envs.single_observation_space.shape[0])
    for _ in range(3):
        obs, *_ = envs.step(np.array([0, 0]))
    assert envs.single_observation_space.contains(obs[0])
    envs.close()
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env("rhex_gym:BipedRHex-v2", n_envs=2, seed=0,
                        wrapper_class=TerrainLabelObservation,
                        wrapper_kwargs={"mode": "dynamic"})
    venv.reset()
    obs, *_ = venv.step(np.array([0, 1]))
    assert obs.shape == (2, venv.observation_space.shape[0])


def test_table_for_other_robot_is_refused():
    from rhex_gym.world.params import RobotParams
    from wrappers.core.table import TableError

    env = gym.make("rhex_gym:BipedRHex-v2", robot=RobotParams(body_mass=3.0))
    with pytest.raises(TableError, match="made for another robot: body_mass: table 2.5, env 3.0;"):
        TerrainLabelObservation(env)


def test_shipped_assets_by_name_and_terrain_names():
    from rhex_gym.world.track import shipped_tracks
    from wrappers.gym.observation import shipped_tables

    assert "off_table" in shipped_tracks() and {"grounds", "table1"} <= set(shipped_tables())
    env = TerrainLabelObservation(gym.make("rhex_gym:BipedRHex-v2", track="off_table"),
                                  table="table1")
    assert env.terrain_names == ["k30000", "k15000", "k10000", "k8000", "k5000"]
    env = TerrainLabelObservation(gym.make("rhex_gym:BipedRHex-v2", track="uniform:10000"),
                                  table="table1")
    env.reset(seed=0)
    names = []
    for _ in range(8):
        *_, info = env.step(1)
        names.append(info["terrain_label"]["name"])
    assert names[0] == "" and names[-1] == "k10000"
    with pytest.raises(FileNotFoundError, match="shipped tables"):
        TerrainLabelObservation(gym.make("rhex_gym:BipedRHex-v2"), table="nosuch")
    with pytest.raises(ValueError, match="shipped tracks"):
        gym.make("rhex_gym:BipedRHex-v2", track="nosuch")


def test_an_env_without_stride_traces_is_refused_at_construction():
    with pytest.raises(TypeError, match="info\\['stride'\\]"):
        TerrainLabelObservation(gym.make("CartPole-v1"))


def test_label_age_counts_strides_since_the_label_changed():
    from wrappers.gym.observation import MAX_AGE

    env = TerrainLabelObservation(StubEnv(), table=synthetic_table(), mode="static")
    obs, _ = env.reset(seed=0)
    assert obs[-2:].tolist() == [0.0, MAX_AGE]  # no label, no steady stride yet
    held, ages = [], []
    for _ in range(10):
        obs, *_, info = env.step(0)
        held.append(info["terrain_label"]["held_label"])
        ages.append(obs[-2])
    for k in range(1, 10):  # the age restarts where the held label changes, else grows
        assert ages[k] == (0.0 if held[k] != held[k - 1] else min(ages[k - 1] + 1, MAX_AGE))
    assert 0.0 in ages[1:] and max(ages) >= 2
    plain = TerrainLabelObservation(StubEnv(), table=synthetic_table(), label_age=False)
    assert plain.observation_space.shape[0] == env.observation_space.shape[0] - 2
