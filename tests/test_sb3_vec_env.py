"""``SB3VecEnv``: the native vector env (and Gymnasium's ``SyncVectorEnv``) through SB3's
``VecEnv`` API, against SB3's ``DummyVecEnv`` of single envs; PPO and ``VecNormalize`` on it."""

from functools import partial

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, SyncVectorEnv, VectorObservationWrapper

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.monitor import Monitor  # noqa: E402
from stable_baselines3.common.vec_env import (  # noqa: E402
    DummyVecEnv,
    VecCheckNan,
    VecEnv,
    VecMonitor,
    VecNormalize,
)

import rhex_gym  # noqa: E402, F401
from wrappers.gym.sb3_vec_env import SB3VecEnv  # noqa: E402

ENV_ID = "rhex_gym:BipedRHex-v2"
# 1.5 m of firm ground and 5 strides at most: episodes end within the 8 steps compared.
SHORT = {"track": [{"length": 1.5, "stiffness": 30000.0}], "max_episode_steps": 5}
STEPS = 8


def native(n, **kw):
    return gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kw)


def sync(n, mode, **kw):
    return SyncVectorEnv([partial(gym.make, ENV_ID, **kw) for _ in range(n)],
                         autoreset_mode=mode)


def plan(action_mode, n=3, seed=0):
    """Gait switches on sub-env 0, and a long stride on sub-env 2 (gait "long", or the
    longest continuous clock) that reaches the track end at step 3 and 7, before the others
    reach the time limit at step 4: some sub-envs end while the others go on."""
    rng = np.random.default_rng(seed)
    if action_mode == "discrete":
        act = np.tile([0, 4, 2], (STEPS, 1))
        act[:, 0] = rng.choice([0, 1, 4], STEPS)
        return act[:, :n]
    act = np.tile(np.array([0.0, 0.0, 1.0], np.float32)[:, None], (STEPS, 1, 4))
    act[:, 0] = rng.uniform(-1, 0, (STEPS, 4))
    return act[:, :n]


class AppendX(VectorObservationWrapper):
    """Appends each observation's sum: a stateless feature, as the observation wrappers do."""

    def __init__(self, env):
        super().__init__(env)
        low, high = env.single_observation_space.low, env.single_observation_space.high
        self.single_observation_space = spaces.Box(np.append(low, -np.inf).astype(np.float32),
                                                   np.append(high, np.inf).astype(np.float32))
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space,
                                                              env.num_envs)

    def observations(self, observations):
        return np.concatenate([observations, observations.sum(1, keepdims=True)], 1)


CASES = {
    "native-next-discrete": (lambda n, kw: native(n, **kw), "discrete"),
    "native-next-continuous": (lambda n, kw: native(n, **kw), "continuous"),
    "native-same-discrete": (lambda n, kw: native(n, autoreset_mode="same_step", **kw),
                             "discrete"),
    "sync-next-continuous": (lambda n, kw: sync(n, AutoresetMode.NEXT_STEP, **kw), "continuous"),
    "sync-same-discrete": (lambda n, kw: sync(n, AutoresetMode.SAME_STEP, **kw), "discrete"),
    "sync-disabled-discrete": (lambda n, kw: sync(n, AutoresetMode.DISABLED, **kw), "discrete"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_matches_dummy_vec_env_of_single_envs(case):
    factory, action_mode = CASES[case]
    n, seed = 3, 7
    kw = {**SHORT, "action_mode": action_mode}
    ours = SB3VecEnv(factory(n, kw))
    ref = DummyVecEnv([partial(gym.make, ENV_ID, **kw) for _ in range(n)])
    assert ours.seed(seed) == ref.seed(seed) == [7, 8, 9]
    np.testing.assert_allclose(ours.reset(), ref.reset(), rtol=1e-6, atol=1e-6)
    assert ours._seeds == [None] * n  # used once, as SB3's VecEnvs do
    ends, partial_ends = 0, 0
    for act in plan(action_mode, n):
        o1, r1, d1, i1 = ours.step(act)
        o2, r2, d2, i2 = ref.step(act)
        np.testing.assert_allclose(o1, o2, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(r1, r2, rtol=1e-6)
        np.testing.assert_array_equal(d1, d2)
        assert [d["TimeLimit.truncated"] for d in i1] == [d["TimeLimit.truncated"] for d in i2]
        for i in range(n):
            assert ("terminal_observation" in i1[i]) == bool(d2[i])
            if d2[i]:
                np.testing.assert_allclose(i1[i]["terminal_observation"],
                                           i2[i]["terminal_observation"], rtol=1e-6, atol=1e-6)
                np.testing.assert_allclose(ours.reset_infos[i]["x"], ref.reset_infos[i]["x"],
                                           rtol=1e-9)
            # every key of the single env's info (but its trace), as SB3's DummyVecEnv gives
            assert set(i1[i]) == set(i2[i]) - {"stride"}, set(i1[i]) ^ set(i2[i])
            for key in ("x", "forward_speed", "cost_of_transport"):
                np.testing.assert_allclose(i1[i][key], i2[i][key], rtol=1e-9, atol=1e-12)
            for key in ("fell", "stalled", "diverged"):
                assert i1[i][key] == i2[i][key]
        ends += int(d2.sum())
        partial_ends += 0 < d2.sum() < n
    assert ends >= n + 1 and partial_ends >= 2
    ours.close()
    ref.close()


def test_ppo_vec_normalize_and_vec_monitor(tmp_path, monkeypatch):
    monkeypatch.setenv("SB3_LOGDIR", str(tmp_path / "sb3"))  # not an empty /tmp/SB3-* folder
    for action_mode in ("discrete", "continuous"):
        kw = {**SHORT, "action_mode": action_mode}
        env = VecNormalize(VecMonitor(SB3VecEnv(native(4, **kw))))
        model = PPO("MlpPolicy", env, n_steps=8, batch_size=16, n_epochs=1, seed=0,
                    device="cpu")
        model.learn(32)
        assert model.num_timesteps == 32
        assert len(model.ep_info_buffer) > 0  # VecMonitor saw the episodes end
        path = tmp_path / f"vecnormalize_{action_mode}.pkl"
        env.save(path)
        loaded = VecNormalize.load(path, VecMonitor(SB3VecEnv(native(4, **kw))))
        np.testing.assert_array_equal(loaded.obs_rms.mean, env.obs_rms.mean)
        np.testing.assert_array_equal(loaded.obs_rms.var, env.obs_rms.var)
        np.testing.assert_array_equal(loaded.ret_rms.var, env.ret_rms.var)
        raw = env.get_original_obs()
        np.testing.assert_array_equal(loaded.normalize_obs(raw), env.normalize_obs(raw))
        loaded.training = False
        loaded.seed(0)
        obs = loaded.reset()
        action, _ = model.predict(obs, deterministic=True)
        assert loaded.step(action)[0].shape == obs.shape
        env.close()
        loaded.close()


def test_vec_env_api_with_a_wrapped_native_env():
    # SB3 2.x has a checker for gym.Env only (env_checker.check_env): check the VecEnv API.
    n = 2
    inner = native(n, **SHORT)
    env = SB3VecEnv(AppendX(inner), info_keys=("x", "diverged", "touchdowns", "gait"))
    assert isinstance(env, VecEnv) and env.num_envs == n
    assert env.observation_space == env.venv.single_observation_space
    assert env.observation_space.shape == (inner.single_observation_space.shape[0] + 1,)
    assert env.action_space == inner.single_action_space
    env = VecCheckNan(env, raise_exception=True)
    env.seed(1)
    obs = env.reset()
    assert obs.shape == (n, *env.observation_space.shape) and obs.dtype == np.float32
    for _ in range(6):
        obs, rew, done, infos = env.step(np.array([1, 2]))
        assert obs.shape == (n, *env.observation_space.shape) and obs.dtype == np.float32
        assert rew.shape == (n,) and rew.dtype == np.float32
        assert done.shape == (n,) and done.dtype == bool
        assert isinstance(infos, list) and len(infos) == n
        assert all(isinstance(d["x"], float) for d in infos)
        assert all(d["touchdowns"].shape == (2,) and set(d["gait"]) >= {"index", "period"}
                   for d in infos)
        assert [d["gait"]["index"] for d in infos] == [1, 2]
        for i in np.flatnonzero(done):
            t = infos[i]["terminal_observation"]
            assert t.shape == env.observation_space.shape
            assert t[-1] == pytest.approx(float(t[:-1].sum()), rel=1e-5)  # wrapper applied
        np.testing.assert_allclose(obs[:, -1], obs[:, :-1].sum(1), rtol=1e-5)
    # a diverged robot is terminated (not truncated) and reset alone
    vsim = inner.unwrapped.vsim
    vsim.bodies[vsim.n + 1].position = (0.3, np.nan)  # robot 1's first foot
    obs, rew, done, infos = env.step(np.array([1, 1]))
    assert done.tolist() == [False, True] and infos[1]["diverged"] is True
    assert [d["TimeLimit.truncated"] for d in infos] == [False, False]
    assert np.isfinite(obs).all() and rew[1] == 0.0
    assert infos[1]["x"] != env.unwrapped.reset_infos[1]["x"]  # the end, not the new start
    # attributes: one shared vector env, looked up from the outermost wrapper inwards
    assert env.get_attr("max_episode_steps") == [5, 5]
    assert env.get_attr("single_observation_space", indices=[1])[0].shape == obs.shape[1:]
    assert env.has_attr("vsim") and not env.has_attr("no_such_attribute")
    env.set_attr("traces", True)
    assert inner.unwrapped.traces is True
    assert env.env_is_wrapped(AppendX) == [True, True]
    assert env.env_is_wrapped(Monitor, indices=[0]) == [False]
    env.close()


def test_seeds_options_render_and_bad_modes():
    n = 3
    env = SB3VecEnv(native(n, render_mode="rgb_array", **SHORT))
    ref = DummyVecEnv([partial(gym.make, ENV_ID, **SHORT) for _ in range(n)])
    env._seeds = ref._seeds = [11, 4, None]  # not consecutive: passed as a list
    assert env._seed_arg() == [11, 4, None]
    np.testing.assert_allclose(env.reset()[:2], ref.reset()[:2], rtol=1e-6, atol=1e-6)
    env.seed(5)
    assert env._seed_arg() == 5
    env.set_options({"unused": 1})
    assert env._options_arg() == {"unused": 1}
    env.set_options([{"a": 1}, {"a": 2}, {"a": 1}])
    with pytest.raises(ValueError, match="one options dict"):
        env.reset()
    env._reset_options()
    # rendering: SB3's base render tiles venv.render()'s frames
    assert env.render_mode == "rgb_array"
    env.reset()
    frames = env.get_images()
    assert len(frames) == n and frames[0].ndim == 3
    big = env.render()
    assert big.ndim == 3 and big.shape[0] >= frames[0].shape[0]
    assert env.env_method("render", indices=[0, 2])[0] is not None
    env.close()
    # a vector env without a known autoreset mode is refused
    wrapped = gym.vector.VectorWrapper(native(2, **SHORT))
    wrapped.metadata = {}
    with pytest.raises(ValueError, match="autoreset_mode"):
        SB3VecEnv(wrapped)
    with pytest.raises(TypeError, match="VectorEnv"):
        SB3VecEnv(gym.make(ENV_ID))
