"""The stride kernel (``_stride.c``) against the readable reference loop (``reference_loop.py``:
pymunk's public API, ``dynamics.leg_step``, ``belly_force``): bit for bit, one robot and many;
and how the kernel is chosen, loaded and refused."""

import math
import pickle
import subprocess
import sys
import warnings

import numpy as np
import pytest

from rhex_gym.physics import kernel
from rhex_gym.physics.sim import BipedSim
from rhex_gym.physics.stride_sim import StrideSim
from rhex_gym.world.gaits import GAIT_LIBRARY
from rhex_gym.world.params import RobotParams, SimParams
from rhex_gym.world.track import RIGID_DAMPING, RIGID_STIFFNESS, Track

TRACK = Track([
    {"length": 2.0, "stiffness": RIGID_STIFFNESS, "damping": RIGID_DAMPING},
    {"length": 2.0, "stiffness": 30000.0},
    {"length": 2.0, "stiffness": 5000.0, "friction": 0.25},  # slips
    {"length": 2.0, "stiffness": 30000.0, "bearing": 0.41, "hardening": 406.4,
     "drag_hardening": 49.6},  # sand: yields, slides, the belly may touch
    {"length": 2.0, "stiffness": 10000.0, "damping": 0.0, "friction": 0.7},
    {"length": 2.0, "stiffness": 30000.0, "bearing": 2.98, "hardening": 252.0,
     "drag_hardening": 30.8, "viscosity": 3.61, "friction": 0.1},  # mud, with a Coulomb part
    {"length": 5.0, "stiffness": 8000.0, "damping": 250.0},
])


def pair(track=TRACK, gait=GAIT_LIBRARY["default"], robot=None):
    """(kernel sim, reference sim) at the same start."""
    robot = robot or RobotParams()
    return tuple(BipedSim(robot, SimParams(), track, gait, engine=e)
                 for e in ("kernel", "reference"))


def same_stride(a, b) -> None:
    """Two StrideRecords and their sims' states are equal bit for bit."""
    assert np.array_equal(a.log.samples, b.log.samples, equal_nan=True)
    for f in ("energy", "n_done", "fell", "diverged", "min_foot_height", "slip_substeps",
              "belly_substeps"):
        x, y = getattr(a.log, f), getattr(b.log, f)
        assert x == y or (x != x and y != y), (f, x, y)
    assert (a.touchdowns, a.start_errors, a.x_start) == (b.touchdowns, b.start_errors,
                                                         b.x_start) or a.log.diverged
    assert a.x_end == b.x_end or (a.x_end != a.x_end and b.x_end != b.x_end)


def same_state(p: BipedSim, q: BipedSim) -> None:
    sp, sq = p.state(), q.state()
    assert np.array_equal(sp.body, sq.body, equal_nan=True)
    assert np.array_equal(sp.feet, sq.feet, equal_nan=True)
    assert p.contacts == q.contacts


def test_the_kernel_is_built_and_chosen():
    assert kernel.choose("kernel") is not None  # make test installs it (pip install -e .)
    assert BipedSim(RobotParams(), SimParams(), TRACK, GAIT_LIBRARY["default"]).engine == \
        "kernel"


@pytest.mark.parametrize("gait_name", ["default", "short", "long"])
def test_kernel_is_bit_identical_to_the_reference(gait_name):
    gait = GAIT_LIBRARY[gait_name]
    fast, ref = pair(gait=gait)
    slips = bellies = 0
    for _ in range(90):
        a, b = fast.run_stride(gait), ref.run_stride(gait)
        same_stride(a, b)
        same_state(fast, ref)
        slips += a.log.slip_substeps
        bellies += a.log.belly_substeps
        if fast.body_x() > TRACK.length or a.log.fell:
            break
    assert slips > 0, "the slippery segment was not exercised"
    assert fast.body_x() > 12.0, "the mud segment was not crossed"
    assert bellies > 0, "the belly contact was not exercised"
    assert min(c.footprint for c in fast.contacts) <= 0.0


@pytest.mark.parametrize("seed", range(6))
def test_bit_identical_from_violent_starts(seed):
    """Random kicks: fast feet (touchdown fraction clipped), hips spun backwards (negative
    torque saturation, angle wrap), bodies dropped hard, falls."""
    gait = GAIT_LIBRARY["default"]
    rng = np.random.default_rng(seed)
    sims = pair(gait=gait)
    kick = rng.uniform(-1, 1, size=(3, 2)) * np.array([[1.0, 2.0], [8.0, 8.0], [8.0, 8.0]])
    for s in sims:
        for body, (vx, vy) in zip((s.body, *s.feet), kick, strict=True):
            body.velocity = (body.velocity.x + vx, body.velocity.y + vy)
    for _ in range(4):
        a, b = sims[0].run_stride(gait), sims[1].run_stride(gait)
        same_stride(a, b)
        same_state(*sims)
        if a.log.fell or a.log.diverged:
            break


def test_a_zero_division_ends_the_stride_as_diverged_in_both():
    """A leg of zero length: Python raises ZeroDivisionError; the kernel stops the robot at
    the same substep with the same state."""
    sims = pair()
    for s in sims:
        s.run_stride(GAIT_LIBRARY["default"])
        b, f = s.body, s.feet[0]
        f.position, f.velocity = b.position, b.velocity  # the foot on the hip
    a, b = (s.run_stride(GAIT_LIBRARY["default"]) for s in sims)
    assert a.log.diverged and a.log.n_done == 0 and not a.log.fell
    same_stride(a, b)
    same_state(*sims)


def test_non_finite_state_is_diverged_in_both():
    sims = pair()
    for s in sims:
        s.body.velocity = (math.nan, 0.0)
    a, b = (s.run_stride(GAIT_LIBRARY["default"]) for s in sims)
    assert a.log.diverged and b.log.diverged
    same_state(*sims)


@pytest.mark.parametrize("track", [TRACK, Track([{"length": 20.0, "stiffness": 30000.0}])])
def test_a_stride_in_parts_is_bit_identical_to_one_part(track):
    """Rendering runs each stride in parts (a frame after each): the same trajectory."""
    whole = BipedSim(RobotParams(), SimParams(), track, GAIT_LIBRARY["default"])
    parts = BipedSim(RobotParams(), SimParams(), track, GAIT_LIBRARY["default"])
    frames = []
    for k in range(14):  # across the track's grounds (sand, ice, mud included)
        gait = GAIT_LIBRARY[("default", "fast", "long")[k % 3]]
        a = whole.run_stride(gait)
        b = parts.run_stride(gait, frame_every=37, on_frame=lambda: frames.append(1),
                             first_frame=parts.next_frame or 37)
        same_stride(a, b)
        same_state(whole, parts)
    assert len(frames) == round(whole.time / SimParams().dt) // 37


def test_pickled_sim_continues_identically():
    gait = GAIT_LIBRARY["default"]
    a = BipedSim(RobotParams(), SimParams(), TRACK, gait)
    for _ in range(3):
        a.run_stride(gait)
    b = pickle.loads(pickle.dumps(a))
    assert b.engine == "kernel"
    for _ in range(3):
        same_stride(a.run_stride(gait), b.run_stride(gait))
    same_state(a, b)


ROBOTS = (RobotParams(), RobotParams(body_mass=3.0, leg_stiffness=4800.0, stall_torque=5.1),
          RobotParams(body_mass=2.0, leg_damping=58.8, no_load_speed=35.65, foot_mass=0.06,
                      belly_height=0.075))


@pytest.mark.parametrize("engine", ["kernel", "reference"])
def test_robots_of_one_batch_may_differ(engine):
    """Per-robot parameters: robot i of a batch follows a single sim of its own parameters
    (the reference) bit for bit, gaits of different periods included."""
    gaits = [GAIT_LIBRARY[g] for g in ("default", "fast", "long")]
    batch = StrideSim(3, list(ROBOTS), SimParams(), engine)
    singles = [BipedSim(r, SimParams(), TRACK, g, engine="reference")
               for r, g in zip(ROBOTS, gaits, strict=True)]
    for i, g in enumerate(gaits):
        batch.reset_robot(i, TRACK, g, None, 0.0)
    for _ in range(12 if engine == "kernel" else 5):
        rec = batch.run_stride(gaits)
        state = batch.state()
        for i, s in enumerate(singles):
            r = s.run_stride(gaits[i])
            n_valid = r.log.n_done // SimParams().substeps_per_sample
            assert np.array_equal(rec.samples[:n_valid, :, i], r.log.samples)
            assert (rec.energy[i], rec.n_done[i], rec.slip_substeps[i]) == \
                (r.log.energy, r.log.n_done, r.log.slip_substeps)
            assert np.array_equal(state[0, i], s.state().body)
            assert np.array_equal(state[1:, i], s.state().feet)
    assert len(set(batch.time.tolist())) == 3  # three clock periods


def test_robots_that_end_early_are_put_back_as_pymunk_reads_them():
    """Strides of different periods: the robots that end first wait, and are put back to
    their end state; pymunk's own read-out (body.position) agrees with the kernel's, and a
    pickled batch continues identically."""
    gaits = [GAIT_LIBRARY[g] for g in ("default", "long", "fast")]
    sims = [StrideSim(3, RobotParams(), SimParams(), e) for e in ("kernel", "reference")]
    for s in sims:
        for i, g in enumerate(gaits):
            s.reset_robot(i, TRACK, g, None, 0.0)
    for _ in range(3):
        for s in sims:
            s.run_stride(gaits)
    for s in sims:
        public = np.array([(*b.position, *b.velocity) for b in s.bodies]).reshape(3, 3, 4)
        assert np.array_equal(public, s.state())
        assert [s.body_x(i) for i in range(3)] == s.state()[0, :, 0].tolist()
    assert np.array_equal(sims[0].state(), sims[1].state())
    copy = pickle.loads(pickle.dumps(sims[0]))
    assert copy.engine == "kernel"
    for _ in range(3):
        a, b = sims[0].run_stride(gaits), copy.run_stride(gaits)
        assert np.array_equal(a.energy, b.energy) and np.array_equal(a.n_done, b.n_done)
        for i, n_done in enumerate(a.n_done.tolist()):  # rows past n_done are not written
            k = n_done // SimParams().substeps_per_sample
            assert np.array_equal(a.samples[:k, :, i], b.samples[:k, :, i])
    assert np.array_equal(sims[0].state(), copy.state())


def test_a_diverged_body_over_sand_is_the_same_in_both():
    """A non-finite body x over penetrable ground: no belly contact in either."""
    sand = Track([{"length": 50.0, "stiffness": 30000.0, "bearing": 0.41, "hardening": 406.4,
                   "drag_hardening": 49.6}])
    sims = pair(track=sand)
    for s in sims:
        s.run_stride(GAIT_LIBRARY["default"])
        s.body.position = (s.body.position.x, 0.06)  # below the belly's height
        s.body.velocity = (math.inf, 0.0)
    a, b = (s.run_stride(GAIT_LIBRARY["default"]) for s in sims)
    assert a.log.diverged and b.log.diverged
    same_stride(a, b)
    same_state(*sims)


def test_set_robot_changes_masses_and_constants():
    sim = StrideSim(2, RobotParams(), SimParams())
    heavy = RobotParams(body_mass=3.0, foot_mass=0.06)
    sim.set_robot(1, heavy)
    assert [b.mass for b in sim.bodies] == [2.5, 3.0, 0.05, 0.06, 0.05, 0.06]
    assert sim.robots[1] is heavy and sim.constants[1, -1] == 3.0 / SimParams().dt
    with pytest.raises(TypeError, match="RobotParams"):
        sim.set_robot(0, {"body_mass": 3.0})
    with pytest.raises(IndexError, match=r"robot index must be an int in \[0, 2\), got -1"):
        sim.set_robot(-1, heavy)
    with pytest.raises(ValueError, match="one per robot"):
        StrideSim(2, [RobotParams()], SimParams())
    with pytest.raises(ValueError, match=r"RobotParams.body_mass must be .* got -1"):
        RobotParams(body_mass=-1.0)


def test_engine_choice_and_errors(monkeypatch):
    with pytest.raises(ValueError, match="engine: must be one of"):
        kernel.choose("fortran")
    monkeypatch.setenv(kernel.ENV_VAR, "fast")
    with pytest.raises(ValueError, match=r"\$RHEX_GYM_ENGINE"):
        kernel.choose(None)
    monkeypatch.setenv(kernel.ENV_VAR, "reference")
    assert kernel.choose(None) is None and kernel.choose("kernel") is not None


def test_without_a_kernel_auto_warns_once_and_kernel_raises(monkeypatch):
    kernel._warn_once.cache_clear()
    monkeypatch.setattr(kernel, "_load", lambda: RuntimeError("not built here"))
    with pytest.raises(RuntimeError, match="engine='kernel'.*not built here"):
        kernel.choose("kernel")
    with pytest.warns(RuntimeWarning, match="reference loop, about 60x slower"):
        sim = BipedSim(RobotParams(), SimParams(), TRACK, GAIT_LIBRARY["default"],
                       engine="auto")
    assert sim.engine == "reference"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        BipedSim(RobotParams(), SimParams(), TRACK, GAIT_LIBRARY["default"])  # once only
    kernel._warn_once.cache_clear()


def test_a_stale_build_is_refused(monkeypatch, tmp_path):
    other = tmp_path / "_stride.c"
    other.write_text(kernel.SOURCE.read_text() + "\n/* changed */\n")
    monkeypatch.setattr(kernel, "SOURCE", other)
    kernel._load.cache_clear()
    try:
        err = kernel._load()
        assert isinstance(err, RuntimeError) and "stale build" in str(err)
    finally:
        kernel._load.cache_clear()


def test_gym_make_loads_neither_the_classifier_nor_the_wrappers():
    code = ("import sys, gymnasium as gym\n"
            "env = gym.make('rhex_gym:BipedRHex-v2'); env.reset(seed=0); env.step(1)\n"
            "gym.make_vec('rhex_gym:BipedRHex-v2', num_envs=2,\n"
            "             vectorization_mode='vector_entry_point').reset(seed=0)\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'wrappers'))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("gait_name", ["default", "run", "crawl"])
def test_the_kernels_stride_observation_is_the_numpy_one_in_float64(gait_name):
    """rhex_stride_obs against sim.stride_trace, proprio_observation and
    BipedSim.poincare_sample on random errors and torques of several robots: every RMS channel,
    Poincare component, hip angle and speed of the trace equal in float64."""
    from rhex_gym.env import proprio_observation
    from rhex_gym.physics.sim import stride_trace
    from rhex_gym.world.gait import clock_arrays

    module = kernel.choose("kernel")
    gait, params = GAIT_LIBRARY[gait_name], SimParams()
    table = clock_arrays(gait, params.dt, params.substeps_per_sample)
    m, n = table.sample_ref.shape[0] - 1, 5
    rng = np.random.default_rng(3)
    samples = rng.normal(0.0, [[0.2], [0.2], [3.0], [3.0]], (m + 7, 4, n))  # longer than m
    start = rng.normal(0.0, 0.2, (2, n))
    rows = np.array([0, 2, 3, 4])
    rms, p, angle, speed, ref_speed = kernel.stride_observations(
        module, samples, m, rows, start, table.sample_ref, params.trace_period, traces=True)
    sl = {"motor_energy": slice(6, 7), "hip_angle_error_reset": slice(7, 9),
          "hip_speed_error_reset": slice(9, 11), "gait": slice(11, 15)}
    for g, i in enumerate(rows):
        st = stride_trace(table, samples[:m, :, i], start[:, i], gait, params.trace_period)
        want = proprio_observation((15,), sl, st, 0.0, BipedSim.poincare_sample(st), gait)
        assert np.array_equal(rms[g], want[0:6]), (g, rms[g] - want[0:6])
        assert np.array_equal(p[g], BipedSim.poincare_sample(st))
        assert np.array_equal(angle[:-1, :, g], st["hip_angle"])
        assert np.array_equal(angle[-1, :, g], st["end_angle"])
        assert np.array_equal(speed[:, :, g], st["hip_speed"])
        assert np.array_equal(ref_speed, st["ref_speed"])
    assert kernel.stride_observations(module, samples, m, rows, start, table.sample_ref,
                                      params.trace_period)[2:] == (None, None, None)
    for bad_rows in ([0, n], [0, n + 2, 2], [-1, 1]):  # out of range, in any order
        with pytest.raises(ValueError, match="rows must lie in"):
            kernel.stride_observations(module, samples, m, np.array(bad_rows), start,
                                       table.sample_ref, params.trace_period)
    for bad in ({"rows": rows.astype(np.int32)}, {"period": 0.0}, {"m": 1},
                {"rows": rows[None]}):
        args = {"rows": rows, "period": params.trace_period, "m": m, **bad}
        sample_ref = table.sample_ref[:args["m"] + 1]
        with pytest.raises(ValueError, match="observation shapes"):
            kernel.stride_observations(module, samples, args["m"], args["rows"], start,
                                       sample_ref, args["period"])
    for bad, name in ((samples.astype(np.float32), "samples"),
                      (np.asfortranarray(samples), "samples")):  # the C reads it flat
        with pytest.raises(TypeError, match=f"{name} must be a C-contiguous array of float64"):
            kernel.stride_observations(module, bad, m, rows, start, table.sample_ref,
                                       params.trace_period)
    with pytest.raises(TypeError, match="start_errors must be a C-contiguous"):
        kernel.stride_observations(module, samples, m, rows, np.asfortranarray(start),
                                   table.sample_ref, params.trace_period)
    with pytest.raises(TypeError, match="rows must be a C-contiguous array of int64"):
        kernel.stride_observations(module, samples, m, np.arange(n)[::2], start,
                                   table.sample_ref, params.trace_period)
