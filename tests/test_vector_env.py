"""The native vector env against the single env (same physics), and Gymnasium's contract."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils import env_checker
from gymnasium.vector import AutoresetMode

import rhex_gym  # noqa: F401
from rhex_gym.vector_env import BipedRHexVectorEnv
from rhex_gym.world.grounds import GROUNDS, ground_segment

ENV_ID = "rhex_gym:BipedRHex-v2"
INFO_COMPARED = ("x", "forward_speed", "energy", "energy_total", "cost_of_transport",
                 "reward_forward", "reward_energy", "touchdowns", "max_sink", "slip_fraction",
                 "fell", "stalled", "max_footprint_depth", "belly_fraction", "body_height",
                 "diverged", "poincare", "sim_time")
INFO_DICTS = ("gait", "terrain", "robot")


def make_vec(n, **kw):
    return gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kw)


def short_track():
    """Sand, ice and firm ground, 3.2 m: episodes end within a few strides."""
    segs = []
    for name, length in (("sand", 1.2), ("ice", 1.0), ("k30000", 1.0)):
        s = ground_segment(name, length)
        segs.append({k: getattr(s, k) for k in ("length", "stiffness", "damping", "friction",
                                                "bearing", "hardening", "drag_hardening",
                                                "viscosity") if getattr(s, k) is not None})
    return segs


def state_of(single):
    s = single.unwrapped.sim.state()
    return np.concatenate([s.body, s.feet.ravel()])


def compare(kw, n, strides, seed, actions, autoreset="next_step", max_steps=1000,
            engine="kernel", traces=True):
    """Step a vector env (on ``engine``) and n single envs (on the kernel) with the same seeds
    and actions; they must agree bit for bit (states, rewards, info, observations, traces).
    ``traces=False``: without them (the observations then come from the kernel's
    ``rhex_stride_obs`` when no sensor model is on). Returns the worst relative difference of
    state, reward and info values (0), how many episodes ended and how many of those by
    termination."""
    venv = make_vec(n, autoreset_mode=autoreset, max_episode_steps=max_steps, engine=engine,
                    traces=traces, **kw)
    singles = [gym.make(ENV_ID, max_episode_steps=max_steps, **kw) for _ in range(n)]
    vobs, _ = venv.reset(seed=seed)
    sobs = np.array([e.reset(seed=seed + i)[0] for i, e in enumerate(singles)])
    assert np.array_equal(vobs, sobs)
    worst, ended, terminated = 0.0, 0, 0
    pending = np.zeros(n, bool)
    for k in range(strides):
        act = actions(k)
        vobs, vrew, vterm, vtrunc, vinfo = venv.step(act)
        vstate = venv.unwrapped.vsim.state()
        for i, e in enumerate(singles):
            if pending[i]:  # NEXT_STEP: this step resets sub-env i
                o, _ = e.reset()
                r, te, tr = 0.0, False, False
            else:
                o, r, te, tr, info = e.step(act[i])
                vi = vinfo
                if autoreset == "same_step" and (te or tr):
                    vi = vinfo["final_info"]
                for key in INFO_COMPARED:
                    assert vi["_" + key][i], key
                    a, b = np.asarray(info[key], float), np.asarray(vi[key][i], float)
                    assert np.array_equal(a, b, equal_nan=True), (key, a, b)
                    assert np.array_equal(np.isinf(a), np.isinf(b)), key
                    fin = np.isfinite(a)
                    worst = max(worst, float(np.max(np.abs(a[fin] - b[fin])
                                                    / np.maximum(np.abs(a[fin]), 1.0),
                                                    initial=0.0)))
                for key in INFO_DICTS:  # dicts of fields, and the ground's name
                    assert vi["_" + key][i] and info[key].keys() == vi[key].keys(), key
                    for f, v in info[key].items():
                        assert np.array_equal(np.asarray(v, float), vi[key][f][i],
                                              equal_nan=True), (key, f, v, vi[key][f][i])
                assert vi["_ground"][i] and info["ground"] == vi["ground"][i], (k, i)
                if autoreset == "same_step" and (te or tr):
                    assert np.array_equal(vinfo["final_obs"][i], o)
                    o, _ = e.reset()
            assert (te, tr) == (bool(vterm[i]), bool(vtrunc[i])), (k, i)
            ended += te or tr
            terminated += te
            vs = np.concatenate([vstate[0, i], vstate[1, i], vstate[2, i]])
            ss = state_of(e)
            assert np.array_equal(vs, ss, equal_nan=True) and r == float(vrew[i]), (k, i)
            assert np.array_equal(vobs[i], o), (k, i)
            if not traces:
                assert "stride" not in vinfo
            elif not pending[i] and not (autoreset == "same_step" and (te or tr)):
                assert info["stride"] == vinfo["stride"][i], (k, i)
            elif not pending[i]:  # SAME_STEP: the ended stride's trace is in final_info
                assert info["stride"] == vinfo["final_info"]["stride"][i], (k, i)
            worst = max(worst, float(np.max(np.abs(vs - ss) / np.maximum(np.abs(ss), 1.0))))
            worst = max(worst, abs(r - float(vrew[i])) / max(1.0, abs(r)))
        pending = (vterm | vtrunc) if autoreset == "next_step" else np.zeros(n, bool)
    venv.close()
    return worst, ended, terminated


def same_info(a, b) -> bool:
    """Equal infos (NaN equal to NaN)."""
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same_info(a[k], b[k]) for k in a)
    return np.array_equal(a, b, equal_nan=np.asarray(a).dtype.kind == "f")


def discrete_switching(n, seed=0):
    rng = np.random.default_rng(seed)
    plan = rng.integers(0, 9, (200, n))
    return lambda k: plan[k // 3]  # a new gait every 3 strides


def continuous_random(n, seed=0):
    rng = np.random.default_rng(seed)
    plan = rng.uniform(-1, 1, (200, n, 4)).astype(np.float32)
    return lambda k: plan[k // 2]


def test_vector_env_follows_the_single_env_on_table1_for_100_strides():
    worst, *_ = compare({"track": "table1"}, 3, 100, 11, discrete_switching(3))
    assert worst == 0.0, worst


@pytest.mark.parametrize("track, engine", [("mixed", "kernel"), ("random", "kernel"),
                                           ("mixed", "reference")])
def test_vector_env_follows_the_single_env_with_gait_switches(track, engine):
    """N robots in one Space, on the kernel or on the N-robot reference loop, against the
    single env: bit for bit."""
    worst, *_ = compare({"track": track, "privileged": True, "privileged_preview": 0.6}, 4,
                        30 if engine == "kernel" else 12, 5, discrete_switching(4, 1),
                        engine=engine)
    assert worst == 0.0, worst


def test_vector_env_follows_the_single_env_with_continuous_actions():
    worst, *_ = compare({"track": "random", "action_mode": "continuous"}, 4, 30, 2,
                        continuous_random(4))
    assert worst == 0.0, worst


@pytest.mark.parametrize("n, kw, actions", [
    (1, {"track": "mixed"}, discrete_switching(1, 2)),
    (3, {"track": "random", "privileged": True}, discrete_switching(3, 3)),
    (1, {"track": "mixed", "action_mode": "continuous"}, continuous_random(1, 4)),
    (4, {"track": "random", "action_mode": "continuous"}, continuous_random(4, 5))])
def test_without_traces_the_kernels_observations_follow_the_single_env(n, kw, actions):
    """Without traces (and no sensor model) the stride's observation comes from the kernel's
    rhex_stride_obs: bit for bit the single env's numpy, at N = 1 and above."""
    worst, *_ = compare(kw, n, 40, 6, actions, traces=False)
    assert worst == 0.0, worst


def test_the_kernels_observation_of_a_gait_shared_by_several_sub_envs():
    """Five sub-envs on one gait beside one on another, without traces: bit for bit."""
    rng = np.random.default_rng(9)
    plan = rng.integers(0, 9, (40, 2))

    def actions(k):
        a, b = plan[k // 3]
        return np.array([b] + [a] * 5)

    worst, *_ = compare({"track": "mixed"}, 6, 20, 8, actions, traces=False)
    assert worst == 0.0, worst


@pytest.mark.parametrize("kw", [{"track": "mixed"},
                                {"track": "mixed", "sensor": "default",
                                 "robot_variation": "default"}])
def test_a_gait_of_several_sub_envs_follows_the_single_env(kw):
    """Five sub-envs on one gait (their observations computed together) beside one on
    another, with and without the sensor model: bit for bit."""
    rng = np.random.default_rng(4)
    plan = rng.integers(0, 9, (40, 2))

    def actions(k):
        a, b = plan[k // 3]
        return np.array([a] * 5 + [b])

    worst, *_ = compare(kw, 6, 20, 8, actions)
    assert worst == 0.0, worst


@pytest.mark.parametrize("autoreset", ["next_step", "same_step"])
def test_autoreset_matches_single_envs_reset_at_the_end(autoreset):
    worst, ended, _ = compare({"track": short_track(), "action_mode": "continuous"}, 4, 24, 3,
                              continuous_random(4, 2), autoreset=autoreset, max_steps=8)
    assert ended >= 8
    assert worst == 0.0, worst


def test_falls_terminate_as_in_the_single_env():
    from rhex_gym.world.params import RobotParams

    weak = RobotParams(stall_torque=0.4)  # hips too weak to hold the body up: it falls
    worst, ended, terminated = compare({"track": "table1", "robot": weak}, 3, 8, 0,
                                       discrete_switching(3))
    assert terminated >= 3 and worst == 0.0, worst


def test_every_branch_of_the_substep_follows_the_single_env():
    """The kernel's test track (tests/test_kernel.py): slips, granular yield, the belly on
    soil and mud's suction all happen, and the vector env still follows."""
    from tests.test_kernel import TRACK

    fields = ("length", "stiffness", "damping", "friction", "bearing", "hardening",
              "drag_hardening", "viscosity")
    segs = [{k: getattr(g, k) for k in fields if getattr(g, k) is not None}
            for g in TRACK.segments]
    venv = make_vec(3, track=segs)
    venv.reset(seed=4)
    seen = {"slip_fraction": 0.0, "belly_fraction": 0.0, "max_footprint_depth": 0.0}
    for k in range(40):
        *_, info = venv.step(discrete_switching(3, 4)(k))
        for key in seen:
            seen[key] = max(seen[key], float(np.max(info[key])))
    assert all(v > 0.0 for v in seen.values()), seen
    worst, *_ = compare({"track": segs}, 3, 40, 4, discrete_switching(3, 4))
    assert worst == 0.0, worst


def test_make_vec_gives_the_native_env_with_its_metadata():
    env = make_vec(2)
    assert isinstance(env.unwrapped, BipedRHexVectorEnv)
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert env.unwrapped.max_episode_steps == 1000  # from the registration
    single = gym.make(ENV_ID)
    assert env.single_observation_space == single.observation_space
    assert env.single_action_space == single.action_space
    assert env.observation_space.shape == (2, *single.observation_space.shape)
    assert env.action_space.shape == (2,)


def test_gymnasium_checks_of_the_vector_env():
    env = make_vec(3, track="random")
    env_checker.check_reset_seed_determinism(env)
    env_checker.check_reset_options(env)
    env_checker.check_reset_return_type(env)
    env_checker.check_space_limit(env.single_observation_space, "observation")
    env_checker.check_space_limit(env.single_action_space, "action")
    # step determinism and no shared data (the single-env checks assume scalar flags)
    env.action_space.seed(1)
    act = env.action_space.sample()
    o0, _ = env.reset(seed=4)
    s0 = env.step(act)
    o1, _ = env.reset(seed=4)
    s1 = env.step(act)
    assert env_checker.data_equivalence(o0, o1, exact=True)
    for a, b in zip(s0[:4], s1[:4], strict=True):
        assert env_checker.data_equivalence(a, b, exact=True)
    assert same_info(s0[4], s1[4])
    assert not env_checker.data_shares_objects(s0[0], s1[0])
    assert not env_checker.data_shares_objects(s0[4], s1[4])
    o2, _ = env.reset(seed=5)
    assert not np.array_equal(o0, o2)  # another seed, other tracks and noise
    assert o0 in env.observation_space


def test_info_arrays_have_masks_and_units_of_the_single_env():
    env = make_vec(3, track="mixed", traces=True)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0, 1, 7]))
    for key in ("x", "forward_speed", "energy", "cost_of_transport", "touchdowns", "max_sink",
                "slip_fraction", "fell", "stalled", "belly_fraction", "body_height",
                "diverged", "poincare", "gait", "terrain", "stride", "sim_time"):
        assert key in info and info["_" + key].all(), key
    assert info["touchdowns"].shape == (3, 2) and info["poincare"].shape == (3, 4)
    assert info["gait"]["index"].tolist() == [0, 1, 7]
    assert info["x"].dtype == np.float64 and info["terrain"]["friction"].dtype == np.float64
    assert all(set(s) >= {"hip_angle", "ref_angle", "gait"} for s in info["stride"])


def test_a_diverged_sub_env_is_flagged_and_reset_alone():
    env = make_vec(3, track="table1")
    env.reset(seed=0)
    vsim = env.unwrapped.vsim
    vsim.bodies[vsim.n + 1].position = (0.3, math.nan)  # robot 1's first foot
    before = vsim.state()
    _, rew, term, _, info = env.step(np.array([1, 1, 1]))
    assert term.tolist() == [False, True, False]
    assert info["diverged"].tolist() == [False, True, False] and rew[1] == 0.0
    after_others = env.unwrapped.vsim.state()[:, [0, 2]]
    assert np.isfinite(after_others).all() and not np.array_equal(after_others,
                                                                  before[:, [0, 2]])
    obs, rew, term, trunc, info = env.step(np.array([1, 1, 1]))  # NEXT_STEP: robot 1 resets
    assert np.isfinite(env.unwrapped.vsim.state()).all() and rew[1] == 0.0
    assert not term[1] and not trunc[1] and info["_track_length"][1]


def test_bad_input_names_the_field():
    with pytest.raises(ValueError, match="num_envs"):
        BipedRHexVectorEnv(num_envs=0)
    with pytest.raises(ValueError, match="autoreset_mode"):
        BipedRHexVectorEnv(num_envs=2, autoreset_mode="sometimes")
    with pytest.raises(ValueError, match="idle_power"):
        BipedRHexVectorEnv(num_envs=2, idle_power=-1.0)
    env = BipedRHexVectorEnv(num_envs=2)
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(np.array([0, 0]))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="sub-env 1"):
        env.step(np.array([0, 99]))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.array([0, 0, 0]))


def test_every_ground_is_reachable_by_the_vector_env():
    # one sub-env per ground, each on its own uniform track: all step without error
    tracks = [[{"length": 20.0, **{k: v for k, v in vars(ground_segment(g, 20.0)).items()
                                   if v is not None and k != "length"}}] for g in GROUNDS]
    for track, name in zip(tracks, GROUNDS, strict=True):
        env = make_vec(2, track=track)
        _, info = env.reset(seed=0)
        x0 = info["x"].copy()
        for _ in range(3):
            obs, _, term, _, info = env.step(np.array([0, 8]))  # fast and allround walk
        assert np.isfinite(obs).all() and not term.any(), name  # every ground gets under way
        assert (info["x"] - x0 > 0.3).all(), (name, info["x"] - x0)
        assert info["terrain"]["stiffness"].tolist() == [track[0]["stiffness"]] * 2


def test_fuzz_random_tracks_over_every_field_stays_finite():
    from experiments.fuzz_vector_env import fuzz

    out = fuzz(episodes=32, num_envs=16, seed=3, max_steps=6)
    assert out["exceptions"] == 0, out["errors"]
    assert out["non_finite"] == 0 and out["unflagged_non_finite_state"] == 0
    assert out["episodes"] >= 32


def test_tracks_one_per_sub_env():
    tracks = ["table1", [{"length": 5.0, "stiffness": 8000.0}], "uniform:15000"]
    env = BipedRHexVectorEnv(num_envs=3, tracks=tracks)
    _, info = env.reset(seed=0)
    assert info["track_length"].tolist() == [50.0, 5.0, 100.0]
    assert info["terrain"]["stiffness"].tolist() == [30000.0, 8000.0, 15000.0]
    with pytest.raises(ValueError, match="tracks must be a list of 3"):
        BipedRHexVectorEnv(num_envs=3, tracks=tracks[:2])
    with pytest.raises(ValueError, match=r"tracks\[1\]: segment 0: field 'stiffness'"):
        BipedRHexVectorEnv(num_envs=2, tracks=["table1", [{"length": 1.0, "stiffness": -1.0}]])


def test_a_bad_action_leaves_pending_resets_pending():
    # sub-env 0 walks past its 0.4 m track in the first stride; sub-env 1 walks on
    env = BipedRHexVectorEnv(num_envs=2, tracks=[[{"length": 0.4, "stiffness": 20000.0}],
                                                 "table1"])
    env.reset(seed=0)
    _, _, term, trunc, _ = env.step(np.array([1, 1]))
    assert trunc.tolist() == [True, False]
    tracks = list(env.tracks)
    with pytest.raises(ValueError, match="sub-env 1"):
        env.step(np.array([0, 99]))
    assert env._needs_reset.tolist() == [True, False] and env.tracks == tracks
    _, rew, term, trunc, info = env.step(np.array([1, 1]))
    assert info["_track_length"].tolist() == [True, False] and rew[0] == 0.0


def test_vector_track_seeds_match_the_single_env_and_can_be_chosen():
    from rhex_gym.world.track import heldout_track_seed, track_from_seed

    env = BipedRHexVectorEnv(num_envs=3, track="random")
    _, info = env.reset(seed=4)
    singles = [gym.make(ENV_ID, track="random").reset(seed=4 + i)[1]["track_seed"]
               for i in range(3)]
    assert info["track_seed"].tolist() == singles
    held = [heldout_track_seed(k) for k in range(3)]
    _, info = env.reset(seed=4, options={"track_seeds": [held[0], None, held[2]]})
    assert info["track_seed"][0] == held[0] and info["track_seed"][2] == held[2]
    assert env.tracks[2] == track_from_seed("random", held[2])


@pytest.mark.parametrize("autoreset", ["next_step", "same_step"])
def test_a_fall_on_the_last_allowed_stride_is_terminated_and_truncated(autoreset):
    """As Gymnasium's TimeLimit: truncated at max_episode_steps even on a terminating stride."""
    from rhex_gym.world.params import RobotParams

    env = BipedRHexVectorEnv(num_envs=1, track="table1", robot=RobotParams(stall_torque=0.4),
                             max_episode_steps=2, autoreset_mode=autoreset)
    env.reset(seed=0)
    _, _, term, trunc, _ = env.step(np.array([1]))
    assert not term.any() and not trunc.any()
    _, _, term, trunc, _ = env.step(np.array([1]))
    assert term.all() and trunc.all()


def test_an_earlier_strides_traces_are_not_changed_by_later_strides():
    """The clock fields that traces of one gait share are cached read-only across steps."""
    import copy

    env = BipedRHexVectorEnv(num_envs=3, track="table1", traces=True)
    env.reset(seed=0)
    first = env.step(np.array([1, 1, 4]))[4]["stride"]
    kept = copy.deepcopy(list(first))
    for a in ([1, 1, 4], [4, 1, 1], [1, 1, 4]):
        env.step(np.array(a))
    assert list(first) == kept
    with pytest.raises(ValueError):
        first[0]["ref_angle"][0, 0] = 1.0


def test_the_clock_caches_stay_bounded_under_a_new_clock_every_stride():
    """Continuous actions bring a new gait per sub-env and stride: the clock caches keep at
    most StrideSim.clock_cache_size of them, the newest (a cache that only grew took fresh
    memory on every stride)."""
    env = gym.make_vec("rhex_gym:BipedRHex-v2", num_envs=2, vectorization_mode="vector_entry_point",
                       action_mode="continuous", track="mixed", traces=True)
    env.reset(seed=0)
    vsim = env.unwrapped.vsim
    size = vsim.clock_cache_size
    assert size == 2 + 64
    rng = np.random.default_rng(0)
    for _ in range(size // 2 + 8):  # 2 new gaits a stride: past the bound
        actions = rng.uniform(-0.5, 0.5, (2, 4)).astype(np.float32)
        env.step(actions)
        assert len(vsim._tables) <= size and len(env.unwrapped._clocks) <= size
    assert len(vsim._tables) == size
    newest = [env.unwrapped.template.gait_for(a) for a in actions]
    assert all(g in vsim._tables and g in env.unwrapped._clocks for g in newest)
    # least recently used first: a clock held by one sub-env stays while the other's churn
    held = rng.uniform(-0.5, 0.5, 4).astype(np.float32)
    env.step(np.stack([held, rng.uniform(-0.5, 0.5, 4).astype(np.float32)]))
    gait = env.unwrapped.template.gait_for(held)
    table = vsim._tables[gait]
    for _ in range(2 * size):
        *_, info = env.step(np.stack([held, rng.uniform(-0.5, 0.5, 4).astype(np.float32)]))
        if info["_stride"][0]:
            assert vsim._tables[gait] is table


@pytest.mark.parametrize("kw", [{}, {"action_mode": "continuous"},
                                {"action_mode": "continuous", "sensor": "default"}])
def test_a_cached_clock_keeps_none_of_a_strides_arrays(kw):
    """The clock's entry made at a gait's first traced stride keeps its own arrays and views of
    the clock's table, not views of that stride's (which at large N would stay in memory as
    long as the gait is cached): one gait for all, and a gait per sub-env, with and without
    the sensor model (the numpy path)."""
    env = gym.make_vec("rhex_gym:BipedRHex-v2", num_envs=4, vectorization_mode="vector_entry_point",
                       traces=True, **kw)
    env.reset(seed=0)
    continuous = kw.get("action_mode") == "continuous"
    actions = np.random.default_rng(0).uniform(-0.5, 0.5, (4, 4)).astype(np.float32) \
        if continuous else np.full(4, 1)
    *_, info = env.step(actions)
    clocks = list(env.unwrapped._clocks.values())
    assert len(clocks) == (4 if continuous else 1)

    def owner(a: np.ndarray) -> np.ndarray:  # the array whose memory a views
        while isinstance(a.base, np.ndarray):
            a = a.base
        return a

    strides = {id(owner(tr[k])) for tr in info["stride"] for k in ("hip_angle", "hip_speed",
                                                                   "torque", "end_angle")}
    for clock in clocks:
        for name in ("ref", "ref_speed", "end_ref", "end_speed", "gait_row"):
            getattr(clock, name)  # every lazy field made
        held = {**vars(clock), **{"common." + k: v for k, v in clock.common.items()}}
        for key, value in held.items():
            if isinstance(value, np.ndarray):
                assert id(owner(value)) not in strides, key
