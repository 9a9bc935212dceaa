"""The Gymnasium contract of BipedRHex-v2."""

import math
import os
import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rhex_gym  # noqa: F401  (registers the env)
from rhex_gym.world.gaits import GAIT_LIBRARY

# Warnings the checkers may print that are accepted (none at present).
WARNING_WHITELIST: tuple[str, ...] = ()

CONFIGS = [{}, {"action_mode": "continuous"}, {"privileged": True, "track": "random"},
           {"privileged": True, "privileged_preview": 0.6, "track": "random"},
           {"gaits": ["slow", "default"], "track": "uniform:5000"}]


def make(**kwargs):
    return gym.make("rhex_gym:BipedRHex-v2", **kwargs)


def _unexpected(caught):
    return [str(w.message) for w in caught
            if not any(ok in str(w.message) for ok in WARNING_WHITELIST)]


@pytest.mark.parametrize("kwargs", CONFIGS, ids=str)
def test_gymnasium_check_env(kwargs):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(make(**kwargs).unwrapped)
    assert _unexpected(caught) == []


@pytest.mark.parametrize("kwargs", CONFIGS, ids=str)
def test_sb3_check_env(kwargs):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(make(**kwargs))
    assert _unexpected(caught) == []


def test_make_without_prior_import():
    code = ("import gymnasium as gym; e = gym.make('rhex_gym:BipedRHex-v2'); e.reset(seed=0); "
            "print(e.step(0)[1] > 0)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=os.path.dirname(__file__) + "/..")
    assert out.stdout.strip() == "True"


def test_make_vec_steps():
    envs = gym.make_vec("rhex_gym:BipedRHex-v2", num_envs=2)
    obs, _ = envs.reset(seed=1)
    assert obs.shape == (2, *envs.single_observation_space.shape)
    obs, rew, term, trunc, info = envs.step(np.array([0, 1]))
    assert rew.shape == (2,) and np.all(np.isfinite(rew)) and "x" in info
    envs.close()


def _rollout(env, seed, n, actions):
    obs, info = env.reset(seed=seed)
    out = [obs]
    for a in actions[:n]:
        obs, rew, term, trunc, info = env.step(a)
        out.append((obs, rew, term, trunc, info["x"], info["stride"]["hip_angle"]))
        if term or trunc:
            break
    return out


def _same(a, b):
    if isinstance(a, tuple):
        return all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray):
        return np.array_equal(a, b)
    return a == b


def test_same_seed_bit_identical_different_seed_differs():
    actions = [i % 5 for i in range(12)]
    a = _rollout(make(track="random"), 7, 12, actions)
    b = _rollout(make(track="random"), 7, 12, actions)
    c = _rollout(make(track="random"), 8, 12, actions)
    assert all(_same(x, y) for x, y in zip(a, b, strict=True))
    assert not all(_same(x, y) for x, y in zip(a, c, strict=False))


def test_pickle_round_trip_mid_episode():
    env = make().unwrapped
    env.reset(seed=3)
    for _ in range(4):
        env.step(0)
    clone = pickle.loads(pickle.dumps(env))
    for a in (1, 2, 0):
        o1, r1, *_ = env.step(a)
        o2, r2, *_ = clone.step(a)
        assert np.array_equal(o1, o2) and r1 == r2


@pytest.mark.parametrize("kwargs", CONFIGS[:3], ids=str)
def test_rollout_stays_in_observation_space_and_reward_terms_sum(kwargs):
    env = make(**kwargs)
    env.action_space.seed(0)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    for _ in range(30):
        obs, rew, term, trunc, info = env.step(env.action_space.sample())
        assert obs.dtype == np.float32 and env.observation_space.contains(obs)
        assert isinstance(term, bool) and isinstance(trunc, bool)
        assert rew == info["reward_forward"] + info["reward_energy"]
        stride = info["stride"]
        n = len(stride["t"])
        for key in ("hip_angle", "hip_speed", "ref_angle", "ref_speed", "torque"):
            assert stride[key].shape == (n, 2)
        assert info["poincare"].shape == (4,)
        assert set(info["terrain"]) == {"stiffness", "damping", "friction", "bearing",
                                        "hardening", "drag_hardening", "viscosity"}
        assert all(isinstance(v, float) for v in info["terrain"].values())  # no None
        assert info["gait"]["period"] > 0
        if term or trunc:
            obs, info = env.reset()


def test_observation_slices_cover_space():
    env = make(privileged=True).unwrapped
    covered = sorted(i for s in env.obs_slices.values() for i in range(s.start, s.stop))
    assert covered == list(range(env.observation_space.shape[0]))
    obs, _ = env.reset(seed=0)
    assert env.gait_names[env.default_action] == "default"
    obs, *_ = env.step(env.default_action)
    assert obs[env.obs_slices["log10_stiffness"]][0] == pytest.approx(math.log10(30000.0))
    assert obs[env.obs_slices["gait"]] == pytest.approx([0.6, 0.6, 0.9, 0.0])
    assert "| 0-1 | hip_angle_error_rms" in type(env).__doc__


def test_privileged_preview_shows_the_ground_ahead():
    from rhex_gym.world.grounds import ground_segment
    from rhex_gym.world.track import Track

    track = Track([ground_segment("k30000", 1.0), ground_segment("ice", 1.0),
                   ground_segment("sand", 5.0)])
    env = make(track=track, privileged=True, privileged_preview=0.6).unwrapped
    sl = env.obs_slices
    obs, _ = env.reset(seed=0)
    seen = set()
    for _ in range(12):
        x = env.sim.body_x()
        under, ahead = track.segment_at(x), track.segment_at(x + 0.6)
        assert obs[sl["bearing"]][0] == (under.bearing or 0.0)
        assert obs[sl["bearing_ahead"]][0] == (ahead.bearing or 0.0)
        assert obs[sl["friction_ahead"]][0] == pytest.approx(min(ahead.friction or 2.0, 2.0))
        assert obs[sl["log10_stiffness_ahead"]][0] == pytest.approx(math.log10(ahead.stiffness))
        seen.add((under.friction is None and under.bearing is None, ahead.bearing is not None,
                  ahead.friction is not None))
        obs, _, term, trunc, _ = env.step(env.default_action)
        if term or trunc:
            break
    assert (True, False, True) in seen  # firm under the body, ice ahead
    assert (False, True, False) in seen  # ice under the body, sand ahead
    only_ahead = make(track=track, privileged_preview=0.6).unwrapped  # without privileged
    assert list(only_ahead.obs_slices)[-4:] == ["log10_stiffness_ahead", "bearing_ahead",
                                                "hardening_ahead", "friction_ahead"]
    assert make(privileged_preview=0.0).observation_space.shape == make().observation_space.shape
    with pytest.raises(ValueError, match="privileged_preview must be a finite number >= 0"):
        make(privileged_preview=-0.5)


@pytest.mark.parametrize("kwargs, action", [
    ({}, len(GAIT_LIBRARY)), ({}, -1), ({}, 1.5), ({}, "0"), ({}, True), ({}, np.array([0, 1])),
    ({"action_mode": "continuous"}, np.array([0.0, 0.0, np.nan, 0.0], np.float32)),
    ({"action_mode": "continuous"}, np.array([0.0, 0.0, 1.5, 0.0], np.float32)),
    ({"action_mode": "continuous"}, np.zeros(3, np.float32)),
])
def test_invalid_actions_raise(kwargs, action):
    env = make(**kwargs)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be"):
        env.unwrapped.step(action)


@pytest.mark.parametrize("kwargs, fragment", [
    ({"gaits": ["default", "gallop"]}, "unknown gait name 'gallop'"),
    ({"action_mode": "joystick"}, "action_mode must be"),
    ({"energy_cost_weight": -1.0}, "energy_cost_weight must be"),
    ({"track": [{"length": 1.0, "stiffness": -3.0}]}, "segment 0: field 'stiffness'"),
    ({"track": "nowhere"}, "unknown preset"),
])
def test_invalid_arguments_raise(kwargs, fragment):
    with pytest.raises(ValueError, match=fragment):
        make(**kwargs)


def test_invalid_render_mode():
    from rhex_gym.env import BipedRHexEnv

    with pytest.raises(ValueError, match="render_mode must be"):
        BipedRHexEnv(render_mode="ascii")


def test_step_before_reset():
    with pytest.raises(RuntimeError, match="before reset"):
        make().unwrapped.step(0)


def test_non_finite_state_terminates_with_flag_not_exception():
    env = make().unwrapped
    env.reset(seed=0)
    env.sim.body.velocity = (math.nan, 0.0)
    obs, rew, term, trunc, info = env.step(0)
    assert term and info["diverged"] and rew == 0.0
    assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)


def test_fall_terminates():
    """Legs too soft to carry the body (2 x 100 N/m against 25 N): it sinks below 5 cm."""
    from rhex_gym.world.params import RobotParams

    env = make(robot=RobotParams(leg_stiffness=100.0))
    env.reset(seed=0)
    for _ in range(5):
        obs, rew, term, trunc, info = env.step(0)
        if term:
            break
    assert term and info["fell"] and not info["diverged"] and not trunc
    assert info["stride"]["n_valid"] < len(info["stride"]["t"])
    assert env.observation_space.contains(obs)


def test_truncation_at_track_end():
    env = make(track=[{"length": 1.5, "stiffness": 20000.0}])
    env.reset(seed=0)
    for n in range(1, 21):  # noqa: B007 (n is read after the loop)
        *_, term, trunc, info = env.step(0)
        if trunc:
            break
    assert trunc and not term and info["x"] >= 1.5 and n < 10


def test_rgb_array_render_and_video(tmp_path):
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    env = make(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (360, 640, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 3  # robot, legs, ground, sky
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(make(render_mode="rgb_array"), str(tmp_path / "video"),
                      disable_logger=True)
    env.unwrapped.set_record_video_wrapper(env)  # every frame from inside the strides
    env.reset(seed=0)
    sim_time = 0.0
    for _ in range(6):
        *_, info = env.step(0)
        sim_time += info["gait"]["period"]
    frames = len(env.recorded_frames)
    env.close()
    assert any(p.suffix == ".mp4" for p in (tmp_path / "video").iterdir())
    # frames at render_fps of simulated time: the video plays at true speed
    assert abs(frames / env.metadata["render_fps"] - sim_time) <= 0.1


def test_frames_inside_a_stride_show_the_legs_moving_and_the_ground():
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    env = make(render_mode="rgb_array_list", track="uniform:30000")
    env.reset(seed=0)
    env.render()
    env.step(1)
    frames = env.render()
    assert len(frames) == 15  # 0.6 s at 25 frames per simulated second
    robot = [f[40:GROUND_ROW].astype(int) for f in frames]
    assert all(np.abs(a - b).sum() > 0 for a, b in zip(robot, robot[1:], strict=False))
    ground = {}
    for track in ("uniform:30000", [{"length": 10.0, "stiffness": 30000.0, "bearing": 0.41,
                                     "hardening": 406.4, "drag_hardening": 49.6}]):
        e = make(render_mode="rgb_array", track=track)
        e.reset(seed=0)
        ground[str(track)[:8]] = e.render()[GROUND_ROW + 2:].astype(int)
    a, b = ground.values()
    assert np.abs(a - b).mean() > 20  # sand and k30000 look different where the ground is


GROUND_ROW = 260  # render.GROUND_Y


def test_continuous_action_of_a_library_gait_walks_like_it():
    """The continuous space reaches the library: `run`'s action runs as `run` does."""
    from rhex_gym.world.gaits import continuous_from_gait

    speeds = {}
    for mode in ("discrete", "continuous"):
        env = gym.make("rhex_gym:BipedRHex-v2", track="uniform:30000", action_mode=mode)
        env.reset(seed=0)
        base = env.unwrapped
        action = (base.gait_names.index("run") if mode == "discrete"
                  else continuous_from_gait(GAIT_LIBRARY["run"]))
        x0 = None
        for i in range(16):
            _, _, term, trunc, info = env.step(action)
            assert not (term or trunc)
            if i == 5:
                x0, t0 = info["x"], base.sim.time
        speeds[mode] = (info["x"] - x0) / (base.sim.time - t0)
    assert speeds["discrete"] > 0.8  # m/s: the runner, not a walker (<= 0.62 m/s)
    assert speeds["continuous"] == pytest.approx(speeds["discrete"], rel=0.01)


def test_every_info_key_is_documented_with_a_unit():
    import inspect

    from rhex_gym.env import RESET_INFO, STEP_INFO, BipedRHexEnv

    env = BipedRHexEnv(track="mixed")
    _, info = env.reset(seed=0)
    assert set(info) == {k for k, *_ in RESET_INFO}
    _, _, _, _, info = env.step(1)
    assert set(info) == {k for k, *_ in STEP_INFO}
    doc = inspect.getdoc(BipedRHexEnv)
    for key, _, unit, _ in STEP_INFO + RESET_INFO:
        assert f"| {key} |" in doc and unit
    from rhex_gym.physics.sim import StrideTrace

    kinds = {"float": float, "bool": bool, "dict": dict, "str": str, "StrideTrace": StrideTrace}
    for key, kind, _, _ in STEP_INFO:  # the documented type or shape is the real one
        value = info[key]
        if kind in kinds:
            assert isinstance(value, kinds[kind]), (key, kind, type(value))
        else:
            shape = tuple(int(d) for d in kind.split(")")[0].strip("(").split(",") if d)
            assert np.shape(value) == shape, (key, kind, np.shape(value))
    assert info["touchdowns"].dtype == np.int64
    # the observation table keeps its rows together in help()
    rows = [line for line in doc.splitlines() if line.startswith("| ")]
    assert any(line.startswith("| 0-1 | hip_angle_error_rms") for line in rows)


def test_random_tracks_come_from_training_seeds_and_held_out_seeds_cannot_meet_them():
    from rhex_gym.env import BipedRHexEnv
    from rhex_gym.world.track import (
        HELDOUT_TRACK_SEED0,
        TRAIN_TRACK_SEEDS,
        heldout_track_seed,
        track_from_seed,
    )

    env = BipedRHexEnv(track="random")
    seeds = []
    for k in range(20):
        _, info = env.reset(seed=k)
        seeds.append(info["track_seed"])
        assert env.track == track_from_seed("random", info["track_seed"])
    assert all(0 <= s < TRAIN_TRACK_SEEDS for s in seeds) and len(set(seeds)) == 20
    assert HELDOUT_TRACK_SEED0 >= TRAIN_TRACK_SEEDS  # the ranges cannot meet
    held = heldout_track_seed(3)
    _, info = env.reset(seed=0, options={"track_seed": held})
    assert info["track_seed"] == held and env.track == track_from_seed("random", held)
    _, info = BipedRHexEnv(track="table1").reset(seed=0)
    assert info["track_seed"] == -1
    with pytest.raises(ValueError, match="random track preset"):
        BipedRHexEnv(track="table1").reset(seed=0, options={"track_seed": 5})
    with pytest.raises(ValueError, match="held-out track index"):
        heldout_track_seed(-1)


def test_every_info_key_of_the_wrappers_and_the_vector_env_is_documented():
    """Each key of info (reset and step) is named in the docstring of what adds it: the vector
    env's, and the label wrappers' (``info["terrain_label"]``, each of its keys)."""
    import inspect

    from rhex_gym.vector_env import BipedRHexVectorEnv
    from wrappers import TerrainLabelObservation
    from wrappers.gym.vector_observation import VectorTerrainLabelObservation

    venv = BipedRHexVectorEnv(num_envs=2, track="mixed")
    doc = inspect.getdoc(BipedRHexVectorEnv)
    _, reset_info = venv.reset(seed=0)
    *_, step_info = venv.step(np.array([1, 1]))
    for key in [*reset_info, *step_info]:
        if not key.startswith("_"):
            assert f"``{key}``" in doc, key
    wrapped = TerrainLabelObservation(gym.make("rhex_gym:BipedRHex-v2", track="mixed"))
    wrapped.reset(seed=0)
    *_, info = wrapped.step(1)
    doc = inspect.getdoc(TerrainLabelObservation)
    assert "``info[\"terrain_label\"]``" in doc
    for key in info["terrain_label"]:
        assert f"``{key}``" in doc, key
    vwrapped = VectorTerrainLabelObservation(BipedRHexVectorEnv(num_envs=2, track="mixed"))
    vwrapped.reset(seed=0)
    *_, info = vwrapped.step(np.array([1, 1]))
    doc = inspect.getdoc(VectorTerrainLabelObservation)
    for key in info["terrain_label"]:
        assert f"``{key}``" in doc, key


@pytest.mark.filterwarnings("ignore:.*BipedRHex-v1 is out of date")
def test_v1_offers_the_nine_gaits_of_the_stored_policies_and_v2_all_twelve():
    from rhex_gym.world.gaits import V1_GAITS

    for kwargs in ({}, {"gaits": None}):
        v1 = gym.make("rhex_gym:BipedRHex-v1", **kwargs)
        assert v1.unwrapped.gait_names == V1_GAITS and v1.action_space.n == 9
        vec = gym.make_vec("rhex_gym:BipedRHex-v1", num_envs=2,
                           vectorization_mode="vector_entry_point", **kwargs)
        assert vec.single_action_space.n == 9
        vec.close()
        v2 = gym.make("rhex_gym:BipedRHex-v2", **kwargs)
        assert v2.unwrapped.gait_names == tuple(GAIT_LIBRARY) and v2.action_space.n == 12
    assert gym.make("rhex_gym:BipedRHex-v1", gaits=["run"]).action_space.n == 1
    # a gait is the same action in both: v1's stride under action i is v2's under i
    e1, e2 = gym.make("rhex_gym:BipedRHex-v1"), gym.make("rhex_gym:BipedRHex-v2")
    e1.reset(seed=3)
    e2.reset(seed=3)
    o1, o2 = e1.step(7)[0], e2.step(7)[0]
    assert np.array_equal(o1, o2)


def test_a_continuous_action_plays_the_clipped_clock():
    """gait_for checks and clips in Python floats: the clock of np.clip(action, -1, 1), for
    actions at and just past the box's edges too."""
    from rhex_gym.world.gaits import gait_from_continuous

    env = gym.make("rhex_gym:BipedRHex-v2", action_mode="continuous").unwrapped
    rng = np.random.default_rng(0)
    edges = [-1.0000009, -1.0, -0.0, 0.0, 1.0, 1.0000009]
    for _ in range(500):
        a = rng.uniform(-1, 1, 4)
        a[rng.integers(4)] = rng.choice(edges)
        for action in (a, a.astype(np.float32), a.tolist()):
            want = gait_from_continuous(np.clip(np.asarray(action, np.float64), -1, 1),
                                        env.clock_ranges)
            assert env.gait_for(action) == want
    for bad in ([np.nan, 0, 0, 0], [1.1, 0, 0, 0], [0, 0, 0], [[0, 0, 0, 0]]):
        with pytest.raises(ValueError, match="finite array of shape"):
            env.gait_for(np.array(bad))
