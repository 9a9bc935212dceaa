"""Robots that vary (``rhex_gym/world/variation.py``): the draws reach the physics, seeding repeats
them, fixed values work, bad ranges are refused by name, and without variation nothing is
drawn."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import rhex_gym  # noqa: F401
from rhex_gym.world.params import RobotParams
from rhex_gym.world.variation import DEFAULT_VARIATION, check_variation, draw_robot

ENV_ID = "rhex_gym:BipedRHex-v2"


def walk(env, seed, strides=12, options=None):
    obs, info = env.reset(seed=seed, options=options)
    out = [obs]
    for k in range(strides):
        obs, rew, term, trunc, _ = env.step(k % 9)
        out += [obs, rew]
        if term or trunc:
            break
    return out, info


def same(a, b) -> bool:
    return len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def test_the_drawn_robot_is_the_one_simulated():
    # no start noise: the variation's draws come first from the same generator
    env = gym.make(ENV_ID, track="mixed", robot_variation="default", reset_noise_scale=0.0)
    drawn, info = walk(env, 5)
    robot = env.unwrapped.sim.robot
    assert info["robot"] == dataclasses.asdict(robot) and robot != RobotParams()
    assert env.unwrapped.sim.body.mass == robot.body_mass
    assert [f.mass for f in env.unwrapped.sim.feet] == [robot.foot_mass] * 2
    # the same walk with those values fixed (no variation) is the same, bit for bit
    plain = gym.make(ENV_ID, track="mixed", reset_noise_scale=0.0)
    fixed, _ = walk(plain, 5, options={"robot": info["robot"]})
    assert same(drawn, fixed)
    nominal, _ = walk(plain, 5)
    assert not same(drawn, nominal)


def test_seeding_repeats_the_draws_and_each_reset_draws_anew():
    env = gym.make(ENV_ID, robot_variation="default")
    a = env.reset(seed=3)[1]["robot"]
    b = env.reset()[1]["robot"]
    assert env.reset(seed=3)[1]["robot"] == a and a != b
    for k, (lo, hi) in DEFAULT_VARIATION.items():
        assert lo * getattr(RobotParams(), k) <= a[k] <= hi * getattr(RobotParams(), k)
    assert a["hip_kp"] == RobotParams().hip_kp  # not varied
    *_, info = env.step(1)
    assert info["robot"] == env.unwrapped.sim.batch.robots[0].__dict__


def test_without_variation_nothing_is_drawn():
    rng = np.random.default_rng(0)
    state = rng.bit_generator.state
    nominal = RobotParams()
    assert draw_robot(nominal, {}, rng) is nominal  # the nominal robot itself
    assert rng.bit_generator.state == state
    env = gym.make(ENV_ID, track="random")
    env.reset(seed=0)
    assert env.unwrapped.sim.robot is env.unwrapped.robot


@pytest.mark.parametrize("spec, message", [
    ({"body_mass": (1.2, 0.8)}, r"robot_variation\['body_mass'\]: needs finite factors"),
    ({"body_mass": (-0.1, 1.2)}, r"0 < lo <= hi, got \(-0.1, 1.2\)"),
    ({"leg_stiffness": (0.8, float("inf"))}, r"robot_variation\['leg_stiffness'\]"),
    ({"mass": (0.8, 1.2)}, r"'mass' is not a RobotParams field"),
    ({"body_mass": 1.2}, r"must be a pair \(lo, hi\)"),
    ("wide", r"must be None, 'default' or a mapping"),
])
def test_bad_ranges_are_refused_by_name(spec, message):
    with pytest.raises(ValueError, match=message):
        check_variation(spec)
    with pytest.raises(ValueError, match=message):
        gym.make(ENV_ID, robot_variation=spec)


def test_bad_fixed_values_are_refused_by_name():
    env = gym.make(ENV_ID)
    with pytest.raises(ValueError, match="RobotParams.body_mass must be a positive"):
        env.reset(options={"robot": {"body_mass": -1.0}})
    with pytest.raises(ValueError, match=r"\['mass'\] are not RobotParams fields"):
        env.reset(options={"robot": {"mass": 3.0}})


def follow(venv, singles, strides: int, plan) -> int:
    """Step ``venv`` and its single envs alike (NEXT_STEP: a sub-env that ended resets on the
    next step, its single env then too); every observation, reward and robot must be equal.
    Returns how many episodes ended."""
    pending = np.zeros(len(singles), bool)
    ended = 0
    for k in range(strides):
        act = plan(k)
        obs, rew, term, trunc, info = venv.step(act)
        for i, s in enumerate(singles):
            if pending[i]:
                o, sinfo = s.reset()
                assert np.array_equal(obs[i], o) and rew[i] == 0.0, (k, i)
            else:
                o, r, te, tr, sinfo = s.step(int(act[i]))
                assert np.array_equal(obs[i], o) and r == rew[i], (k, i)
                assert (te, tr) == (term[i], trunc[i])
                if "stride_true" in sinfo:
                    assert info["stride"][i] == sinfo["stride"]
                    assert info["stride_true"][i] == sinfo["stride_true"]
            assert all(info["robot"][key][i] == v for key, v in sinfo["robot"].items())
        pending = term | trunc
        ended += int(pending.sum())
    return ended


def test_vector_env_draws_per_sub_env_as_the_single_env():
    n = 3
    kw = {"track": "mixed", "robot_variation": "default", "max_episode_steps": 5}
    venv = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kw)
    singles = [gym.make(ENV_ID, **kw) for _ in range(n)]
    obs, info = venv.reset(seed=11)
    for i, s in enumerate(singles):
        o, sinfo = s.reset(seed=11 + i)
        assert np.array_equal(obs[i], o)
        assert all(info["robot"][k][i] == v for k, v in sinfo["robot"].items())
    assert follow(venv, singles, 16, lambda k: np.array([(k + i) % 9 for i in range(n)])) >= 6
    _, info = venv.reset(options={"robot": [{"body_mass": 3.0}, None, {"stall_torque": 5.0}]})
    assert info["robot"]["body_mass"][0] == 3.0 and info["robot"]["stall_torque"][2] == 5.0
    assert venv.unwrapped.vsim.bodies[0].mass == 3.0
    for _ in range(7):  # past an autoreset (5 strides an episode): the fixed values stay
        *_, info = venv.step(np.array([1, 1, 1]))
    assert info["_robot"][0] and info["robot"]["body_mass"][0] == 3.0
    assert info["robot"]["stall_torque"][2] == 5.0


def test_sensor_model_changes_what_is_measured_never_the_physics():
    from rhex_gym.world.sensors import DEFAULT_SENSOR

    plain = gym.make(ENV_ID, track="mixed")
    noisy = gym.make(ENV_ID, track="mixed", sensor="default")
    plain.reset(seed=2)
    noisy.reset(seed=2)
    for k in range(10):
        _, r1, *_, a = plain.step(k % 9)
        _, r2, *_, b = noisy.step(k % 9)
        assert r1 == r2 and a["x"] == b["x"]  # the same physics
        assert b["stride_true"] == a["stride"]  # the true trace is the noise-free env's
        err = b["stride"]["hip_angle"] - a["stride"]["hip_angle"]
        count = DEFAULT_SENSOR.count
        assert np.allclose(np.round(b["stride"]["hip_angle"] / count) * count,
                           b["stride"]["hip_angle"], rtol=0, atol=1e-12)  # whole counts
        assert np.abs(err).max() < DEFAULT_SENSOR.offset + 6 * DEFAULT_SENSOR.angle_noise + count
        assert np.allclose(np.diff(np.concatenate([b["stride"]["hip_angle"],
                                                   b["stride"]["end_angle"][None]]), axis=0)
                           / 0.001, b["stride"]["hip_speed"])  # speed: encoder differences
    assert "stride_true" not in a
    offsets = [noisy.reset(seed=s)[1] and noisy.unwrapped._offsets.copy() for s in (4, 4, 5)]
    assert np.array_equal(offsets[0], offsets[1]) and not np.array_equal(offsets[0], offsets[2])


@pytest.mark.parametrize("spec, message", [
    ({"angle_noise": -1.0}, r"SensorModel.angle_noise must be a finite number >= 0, got -1.0"),
    ({"counts_per_rev": 10.5}, r"SensorModel.counts_per_rev must be a whole number"),
    ({"noise": 0.1}, r"\['noise'\] are not SensorModel fields"),
    ("loud", "sensor: must be None, 'default'"),
])
def test_bad_sensor_models_are_refused_by_name(spec, message):
    with pytest.raises(ValueError, match=message):
        gym.make(ENV_ID, sensor=spec)


def test_vector_env_measures_as_the_single_env():
    """With a sensor model, through episode ends (truncations and falls)."""
    n = 3
    weak = RobotParams(stall_torque=0.6)  # some of its gaits fall
    for robot, steps in ((None, 5), (weak, 1000)):
        kw = {"track": "mixed", "sensor": "default", "robot_variation": "default",
              "max_episode_steps": steps, "robot": robot}
        venv = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point",
                            traces=True, **kw)
        singles = [gym.make(ENV_ID, **kw) for _ in range(n)]
        obs, _ = venv.reset(seed=21)
        for i, s in enumerate(singles):
            assert np.array_equal(obs[i], s.reset(seed=21 + i)[0])
        assert follow(venv, singles, 14, lambda k: np.array([(2 * k + i) % 9
                                                             for i in range(n)])) >= 3
