"""The lean substep (memoryviews on pymunk's bodies, inlined physics) against the plain-API
reference (body.position / body.force / space.step and dynamics.leg_step): bit-identical."""

import math

import numpy as np
import pytest

from rhex_gym.gaits import GAIT_LIBRARY
from rhex_gym.params import RobotParams, SimParams
from rhex_gym.sim import BipedSim
from rhex_gym.track import RIGID_DAMPING, RIGID_STIFFNESS, Track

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


def test_probe_finds_the_body_layout():
    sim = BipedSim(RobotParams(), SimParams(), TRACK, GAIT_LIBRARY["default"])
    assert sim.views.ok
    body = sim.body
    body.velocity = (0.125, -0.25)
    assert tuple(sim.views.views[0][2:4]) == (0.125, -0.25)
    body.force = (3.0, 4.0)
    assert tuple(sim.views.force_views[0]) == (3.0, 4.0)


@pytest.mark.parametrize("gait_name", ["default", "short", "long"])
def test_lean_stride_is_bit_identical_to_plain_api(gait_name):
    gait = GAIT_LIBRARY[gait_name]
    lean = BipedSim(RobotParams(), SimParams(), TRACK, gait)
    plain = BipedSim(RobotParams(), SimParams(), TRACK, gait)
    slips = bellies = 0
    for _ in range(90):
        a, b = lean.run_stride(gait), plain.run_stride(gait, plain_api=True)
        sa, sb = lean.state(), plain.state()
        assert np.array_equal(sa.body, sb.body) and np.array_equal(sa.feet, sb.feet)
        assert a.log.samples == b.log.samples
        assert (a.log.energy, a.log.slip_substeps, a.touchdowns, a.log.min_foot_height) == \
            (b.log.energy, b.log.slip_substeps, b.touchdowns, b.log.min_foot_height)
        assert [c.hold_x for c in lean.contacts] == [c.hold_x for c in plain.contacts]
        slips += a.log.slip_substeps
        assert (a.log.fell, a.log.belly_substeps) == (b.log.fell, b.log.belly_substeps)
        bellies += a.log.belly_substeps
        if sa.body[0] > TRACK.length or a.log.fell:
            break
    assert slips > 0, "the slippery segment was not exercised"
    assert lean.body_x() > 8.5, "the penetrable segment was not reached"
    assert lean.body_x() > 12.0, "the mud segment was not crossed"
    assert bellies > 0, "the belly contact was not exercised"


COMPLIANT = Track([
    {"length": 2.0, "stiffness": RIGID_STIFFNESS, "damping": RIGID_DAMPING},
    {"length": 3.0, "stiffness": 30000.0},
    {"length": 3.0, "stiffness": 5000.0, "damping": 0.0},
    {"length": 10.0, "stiffness": 8000.0, "damping": 250.0},
])


def test_compliant_loop_drops_exactly_the_ground_statements():
    """The generated loop is run_stride minus each statement whose first line is tagged, found
    independently here through the syntax tree."""
    import ast
    import inspect
    import textwrap

    from rhex_gym import _lean_stride

    full = textwrap.dedent(inspect.getsource(_lean_stride.run_stride))
    lines = full.splitlines(keepends=True)
    drop = set()
    for node in ast.walk(ast.parse(full)):
        if isinstance(node, ast.stmt) and lines[node.lineno - 1].rstrip().endswith(
                ("# soil", "# slip")):
            drop.update(range(node.lineno - 1, node.end_lineno))
    expected = "".join(line for i, line in enumerate(lines) if i not in drop)
    expected = expected.replace("def run_stride(", "def run_stride_compliant(", 1)
    assert _lean_stride.run_stride_compliant.source == expected
    assert full.count("# soil") >= 5 and full.count("# slip") >= 9 and len(drop) > 60
    assert COMPLIANT.compliant_only and not TRACK.compliant_only


def test_a_foot_still_on_penetrable_ground_keeps_the_full_loop():
    gait = GAIT_LIBRARY["fast"]
    sim = BipedSim(RobotParams(), SimParams(), TRACK, gait)
    sim.track = COMPLIANT  # replaced under the robot: its feet keep their grounds' laws
    sim.contacts[0].bearing, sim.contacts[0].in_contact = 25.0, True
    assert not sim._compliant_now()
    sim.contacts[0].bearing, sim.contacts[0].friction = math.inf, 0.3
    assert not sim._compliant_now()
    sim.contacts[0].friction = math.inf
    assert sim._compliant_now()


@pytest.mark.parametrize("gait_name", ["default", "fast", "cautious"])
def test_compliant_loop_is_bit_identical(gait_name, monkeypatch):
    """On Eq. 7 ground only, the sim uses run_stride_compliant: same results as the full lean
    loop and as the plain API."""
    from rhex_gym import _lean_stride, sim

    gait = GAIT_LIBRARY[gait_name]
    sims = [BipedSim(RobotParams(), SimParams(), COMPLIANT, gait) for _ in range(3)]
    calls = []
    monkeypatch.setattr(sim, "run_stride_compliant",
                        lambda *a: calls.append(1) or _lean_stride.run_stride_compliant(*a))
    for _ in range(40):
        a = sims[0].run_stride(gait)
        b = _lean_stride.run_stride((sims[1].body, *sims[1].feet), sims[1].space, sims[1].views,
                                    sims[1].contacts, sims[1].clock_table(gait), sims[1].robot,
                                    sims[1].params.dt, sims[1]._ground_at, sims[1].FALL_HEIGHT,
                                    sims[1]._belly_on_soil)
        c = sims[2].run_stride(gait, plain_api=True)
        states = [s.state() for s in sims]
        for other in states[1:]:
            assert np.array_equal(states[0].body, other.body)
            assert np.array_equal(states[0].feet, other.feet)
        assert a.log.samples == b.samples == c.log.samples
        assert a.log.energy == b.energy == c.log.energy
    assert len(calls) == 40 and sims[0].body_x() > 5.5  # past the undamped segment


def test_pickled_sim_continues_identically():
    import pickle

    gait = GAIT_LIBRARY["default"]
    a = BipedSim(RobotParams(), SimParams(), TRACK, gait)
    for _ in range(3):
        a.run_stride(gait)
    b = pickle.loads(pickle.dumps(a))
    assert b.views.ok
    for _ in range(3):
        a.run_stride(gait)
        b.run_stride(gait)
    assert np.array_equal(a.state().body, b.state().body)


@pytest.mark.parametrize("seed", range(6))
def test_bit_identical_from_violent_starts(seed):
    """Random kicks: fast feet (touchdown fraction clipped), hips spun backwards (negative
    torque saturation, angle wrap), bodies dropped hard."""
    gait = GAIT_LIBRARY["default"]
    rng = np.random.default_rng(seed)
    sims = [BipedSim(RobotParams(), SimParams(), TRACK, gait) for _ in range(2)]
    kick = rng.uniform(-1, 1, size=(3, 2)) * np.array([[1.0, 2.0], [8.0, 8.0], [8.0, 8.0]])
    for s in sims:
        for body, (vx, vy) in zip((s.body, *s.feet), kick, strict=True):
            body.velocity = (body.velocity.x + vx, body.velocity.y + vy)
    for _ in range(4):
        a, b = sims[0].run_stride(gait), sims[1].run_stride(gait, plain_api=True)
        sa, sb = sims[0].state(), sims[1].state()
        assert np.array_equal(sa.body, sb.body, equal_nan=True)
        assert np.array_equal(sa.feet, sb.feet, equal_nan=True)
        assert a.log.samples == b.log.samples or (a.log.diverged and b.log.diverged)
        if a.log.fell or a.log.diverged:
            assert (a.log.fell, a.log.diverged, a.log.belly_substeps) == \
                (b.log.fell, b.log.diverged, b.log.belly_substeps)
            break


@pytest.mark.parametrize("track", [TRACK, Track([{"length": 20.0, "stiffness": 30000.0}])])
def test_a_stride_in_parts_is_bit_identical_to_one_part(track):
    """Rendering runs each stride in parts (a frame after each): the same trajectory, on the
    full loop (soil, slip) and on the compliant-only one."""
    whole = BipedSim(RobotParams(), SimParams(), track, GAIT_LIBRARY["default"])
    parts = BipedSim(RobotParams(), SimParams(), track, GAIT_LIBRARY["default"])
    frames = []
    for k in range(14):  # across the track's grounds (sand, ice, mud included)
        gait = GAIT_LIBRARY[("default", "fast", "long")[k % 3]]
        a = whole.run_stride(gait)
        b = parts.run_stride(gait, frame_every=37, on_frame=lambda: frames.append(1),
                             first_frame=getattr(parts, "next_frame", 37))
        assert a.log.samples == b.log.samples and a.log.energy == b.log.energy
        assert (a.log.n_done, a.log.slip_substeps, a.log.belly_substeps) == \
            (b.log.n_done, b.log.slip_substeps, b.log.belly_substeps)
        assert whole.state().body.tolist() == parts.state().body.tolist()
        assert whole.state().feet.tolist() == parts.state().feet.tolist()
    assert len(frames) == round(whole.time / SimParams().dt) // 37
