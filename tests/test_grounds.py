"""Granular, viscoplastic and slippery ground: yield, sinkage, footprint, sideways hold, mud's
rate dependence and suction, the belly, stalls, slip."""

import math

import gymnasium as gym
import numpy as np
import pytest

import rhex_gym  # noqa: F401
from rhex_gym.physics.dynamics import FootContact, belly_force, leg_step
from rhex_gym.world.grounds import GROUNDS, MIXED_SEQUENCE, ground_name
from rhex_gym.world.params import RobotParams
from rhex_gym.world.track import Segment, Track, mixed_track

ROBOT = RobotParams()
DT = 0.0005


def _press(contact, lookup, depth_rate=-0.2, steps=40, y0=-0.001):
    """Push a foot straight down into the ground from a hip straight above it; returns the
    ground force per substep and the contact. The foot is moved by hand at ``depth_rate``."""
    y = y0
    forces = []
    for _ in range(steps):
        out = leg_step((0.0, y + 0.10), (0.0, 0.0), (0.0, y), (0.0, depth_rate), -0.0, 0.0,
                       contact, lookup, ROBOT, DT)
        forces.append((out.foot_force[0] + out.body_force[0],
                       out.foot_force[1] + out.body_force[1]))
        y += depth_rate * DT
    return np.array(forces), contact


def test_firm_ground_never_yields():
    law = Segment(1.0, 30000.0).contact_law()
    f, c = _press(FootContact(), lambda x: law)
    assert c.footprint == 0.0 and not c.yielding
    assert np.all(f[:, 1] >= 0.0)


def test_penetrable_ground_caps_the_force_at_the_yield_load_and_sinks_plastically():
    seg = Segment(1.0, 30000.0, bearing=10.0, hardening=200.0)
    law = seg.contact_law()
    f, c = _press(FootContact(), lambda x: law, steps=80)
    depth = -c.footprint
    assert depth > 0.0 and c.yielding
    assert np.all(f[:, 1] <= 10.0 + 200.0 * depth + 1e-9)  # never above F_b + k_p depth
    assert f[-1, 1] == pytest.approx(10.0 + 200.0 * depth)  # flowing: at the yield load
    # unloading: lift the foot; the footprint stays (plastic), then is forgotten in the air
    kept = c.footprint
    leg_step((0.0, kept + 0.20), (0.0, 0.0), (0.0, kept + 0.0005), (0.0, 0.1), 0.0, 0.0, c,
             lambda x: law, ROBOT, DT)
    assert c.footprint == kept and not c.in_contact
    leg_step((0.0, 0.2), (0.0, 0.0), (0.0, 0.01), (0.0, 0.1), 0.0, 0.0, c, lambda x: law,
             ROBOT, DT)
    assert c.footprint == 0.0


def test_deep_sinkage_rests_the_belly_and_never_terminates():
    """Ground far too weak for the robot: the feet sink until the belly carries the body; no
    termination (v0 ended the episode at a 5 cm footprint)."""
    env = gym.make("rhex_gym:BipedRHex-v2", track=[{"length": 50.0, "stiffness": 30000.0,
                                                    "bearing": 0.5, "hardening": 10.0}])
    env.reset(seed=0)
    bellies = []
    for _ in range(20):
        obs, rew, term, trunc, info = env.step(0)
        assert not term and np.all(np.isfinite(obs))
        bellies.append(info["belly_fraction"])
    assert max(bellies) > 0.5 and info["max_footprint_depth"] > 0.05
    assert 0.05 < info["body_height"] < ROBOT.belly_height


def test_sand_is_rate_independent_and_mud_is_not():
    """RFT (sand): a yielding foot meets exactly F_b + k_z d, at any intrusion speed; Bingham
    mud adds c v, so it resists a faster intrusion more."""
    excess = {}
    for name in ("sand", "mud"):
        seg = GROUNDS[name]
        law = Segment(1.0, **seg).contact_law()
        for rate in (-0.1, -0.4):
            f, contact = _press(FootContact(), lambda x, law=law: law, depth_rate=rate,
                                steps=int(0.02 / -rate / DT))
            static = seg["bearing"] + seg["hardening"] * -contact.footprint
            assert contact.yielding
            excess[name, rate] = f[-1, 1] - static
    assert excess["sand", -0.1] == pytest.approx(0.0, abs=1e-9)
    assert excess["sand", -0.4] == pytest.approx(0.0, abs=1e-9)
    assert 0.0 < excess["mud", -0.1] < excess["mud", -0.4]
    # c times the difference of the implicit velocities: the hand-set 0.3 m/s, scaled by
    # m/dt over (m/dt + mu + c) (leg straight down); 1%: the two footprints differ slightly
    c, m_dt = GROUNDS["mud"]["viscosity"], ROBOT.foot_mass / DT
    assert excess["mud", -0.4] - excess["mud", -0.1] == pytest.approx(
        c * 0.3 * m_dt / (m_dt + ROBOT.leg_damping + c), rel=0.01)


def test_planted_foot_holds_sideways_up_to_k_x_depth():
    """RFT's horizontal stress grows with depth: a foot at depth d, pushed sideways hard,
    slides at k_x d."""
    seg = GROUNDS["sand"]
    law = Segment(1.0, **seg).contact_law()
    c = FootContact()
    _press(c, lambda x: law, depth_rate=-0.2, steps=300)  # 3 cm deep
    depth = -c.footprint
    assert depth > 0.02
    for _ in range(3):  # a hip torque pushing the foot backwards much harder than k_x d
        y = c.footprint - 1e-5
        out = leg_step((0.05, y + 0.14), (0.0, 0.0), (0.0, y), (0.0, 0.0), 1.0, 0.0, c,
                       lambda x: law, ROBOT, DT)
        depth = -c.footprint
    gx = out.foot_force[0] + out.body_force[0]
    assert c.slipping and abs(gx) == pytest.approx(seg["drag_hardening"] * depth, rel=1e-9)


def test_mud_holds_a_rising_foot_back():
    for name, held in (("mud", True), ("sand", False)):
        law = Segment(1.0, **GROUNDS[name]).contact_law()
        c = FootContact()
        _press(c, lambda x, law=law: law, depth_rate=-0.2, steps=200)
        assert c.footprint < -0.01
        out = leg_step((0.0, 0.0), (0.0, 0.0), (0.0, c.footprint + 0.005), (0.0, 0.3), 0.0,
                       0.0, c, lambda x, law=law: law, ROBOT, DT)
        ground = out.foot_force[1] + out.body_force[1]
        assert not c.in_contact
        # mud: suction -c v; dry grains do not hold a rising foot
        assert ground == pytest.approx(-GROUNDS[name].get("viscosity", 0.0) * 0.3 if held
                                       else 0.0)


def test_belly_force_law():
    assert belly_force(ROBOT.belly_height + 0.01, 0.3, 0.0, ROBOT, DT) == (0.0, 0.0)
    fx, fy = belly_force(ROBOT.belly_height - 0.01, 0.3, -0.1, ROBOT, DT)
    assert fy == pytest.approx(ROBOT.belly_stiffness * 0.01 + ROBOT.belly_damping * 0.1)
    assert fx == pytest.approx(-ROBOT.belly_friction * fy)
    fx, _ = belly_force(ROBOT.belly_height - 0.01, 1e-6, 0.0, ROBOT, DT)  # no reversal
    assert fx == pytest.approx(-ROBOT.body_mass * 1e-6 / DT)
    assert belly_force(ROBOT.belly_height - 0.01, 0.0, 5.0, ROBOT, DT) == (0.0, 0.0)  # rising


def test_belly_acts_only_near_penetrable_ground():
    t = Track([{"length": 5.0, "stiffness": 30000.0}, {"length": 5.0, **GROUNDS["sand"]}])
    reach = ROBOT.belly_half_length
    assert not t.penetrable_near(4.0, reach) and t.penetrable_near(4.95, reach)
    assert t.penetrable_near(7.0, reach) and t.penetrable_near(12.0, reach)  # last continues


def test_stall_truncates_with_info():
    env = gym.make("rhex_gym:BipedRHex-v2", track="uniform:30000", stall_distance=50.0,
                   stall_time=3.0)
    env.reset(seed=0)
    t = 0.0
    for _ in range(20):
        *_, term, trunc, info = env.step(1)
        t += info["gait"]["period"]
        if trunc:
            break
        assert not info["stalled"]
    assert trunc and not term and info["stalled"] and t >= 3.0
    env = gym.make("rhex_gym:BipedRHex-v2", track="uniform:30000")  # defaults: a walker
    env.reset(seed=0)
    for _ in range(30):
        *_, term, trunc, info = env.step(1)
        assert not (term or trunc or info["stalled"])


def test_walker_sinks_into_sand_and_walks_on():
    """(Footprint persistence itself is checked in the yield test above.)"""
    env = gym.make("rhex_gym:BipedRHex-v2", track="uniform:30000").unwrapped
    env.reset(seed=0)
    sand = Track([{"length": 100.0, **GROUNDS["sand"]}])
    env.track = env.sim.track = sand
    env.step(env.gait_names.index("short"))
    footprints = []
    for _ in range(3):
        *_, term, _, _ = env.step(env.gait_names.index("short"))
        footprints += [c.footprint for c in env.sim.contacts]
    assert any(fp < 0 for fp in footprints) and not term  # it sank, and walks on


def test_ice_slips_within_the_friction_cone():
    law = Segment(1.0, 30000.0, friction=0.15).contact_law()
    c = FootContact()
    # a hip torque pushing the foot sideways much harder than 0.15 x the normal load
    slipped = 0
    for i in range(30):
        y = -0.002 - 1e-5 * i
        out = leg_step((0.05, 0.10), (0.0, 0.0), (0.0, y), (0.0, 0.0), 1.0, 0.0, c,
                       lambda x: law, ROBOT, DT)
        gx = out.foot_force[0] + out.body_force[0]
        gy = out.foot_force[1] + out.body_force[1]
        if c.slipping:
            # sliding: |F_x| = mu_c x the normal force of the sticking solution, which differs
            # from the sliding one only by the implicit damping term (here under 20%)
            slipped += 1
            assert 0.15 * gy * 0.8 <= abs(gx) <= 0.15 * gy * 1.2
        else:
            assert abs(gx) <= 0.15 * gy * 1.2
    assert slipped > 0
    env = gym.make("rhex_gym:BipedRHex-v2", track=[{"length": 30.0, **GROUNDS["ice"]}])
    env.reset(seed=0)
    for _ in range(10):
        *_, info = env.step(0)
    assert info["slip_fraction"] > 0.0


@pytest.mark.parametrize("spec, fragment", [
    ({"bearing": 0.0}, "field 'bearing' must be > 0"),
    ({"bearing": -3.0}, "field 'bearing' must be > 0, got -3.0"),
    ({"bearing": 5.0, "hardening": -1.0}, "field 'hardening' must be >= 0"),
    ({"bearing": 5.0, "drag_hardening": math.nan}, "field 'drag_hardening' must be finite"),
    ({"bearing": 5.0, "viscosity": -1.0}, "field 'viscosity' must be >= 0"),
    ({"bearing": 5.0, "flow_friction": 0.4}, "replaced in BipedRHex-v1 by 'drag_hardening'"),
    ({"hardening": 100.0}, "need 'bearing'"),
    ({"viscosity": 1.0}, "need 'bearing'"),
    ({"friction": -0.2}, "field 'friction' must be >= 0"),
])
def test_invalid_ground_values(spec, fragment):
    with pytest.raises(ValueError, match=fragment):
        Track([{"length": 5.0, "stiffness": 20000.0, **spec}])


def test_too_stiff_ground_is_refused():
    with pytest.raises(ValueError, match="segment 0: field 'stiffness' = 100000000.0 N/m exceeds"):
        gym.make("rhex_gym:BipedRHex-v2", track=[{"length": 5.0, "stiffness": 1e8}])


def test_too_viscous_ground_is_refused():
    with pytest.raises(ValueError, match="segment 0: field 'viscosity' = 80.0 N s/m exceeds"):
        gym.make("rhex_gym:BipedRHex-v2", track=[{"length": 5.0, "stiffness": 3e4,
                                                  "bearing": 1.0, "viscosity": 80.0}])


def test_mixed_and_random_presets():
    t = mixed_track()
    assert [ground_name(s) for s in t.segments] == [n for n, _ in MIXED_SEQUENCE]
    assert set(ground_name(s) for s in t.segments) == set(GROUNDS)
    env = gym.make("rhex_gym:BipedRHex-v2", track="random")
    seen = set()
    for seed in range(12):
        env.reset(seed=seed)
        seen |= {ground_name(s) for s in env.unwrapped.track.segments}
    assert seen == set(GROUNDS)


def test_mixed_track_deterministic_and_finite():
    def roll(seed):
        env = gym.make("rhex_gym:BipedRHex-v2", track="mixed")
        env.reset(seed=seed)
        out = []
        for _ in range(40):
            obs, r, term, trunc, info = env.step(env.unwrapped.gait_names.index("slow"))
            assert np.all(np.isfinite(obs)) and math.isfinite(r)
            out.append((obs.tobytes(), r))
            if term or trunc:
                break
        return out
    assert roll(3) == roll(3)


def _walk(ground: str, gaits: list[str], plan: list[int]) -> list[dict]:
    """Walk ``plan`` (gait indices) from the start of a long segment of ``ground``."""
    env = gym.make("rhex_gym:BipedRHex-v2", track=[{"length": 100.0, **GROUNDS[ground]}],
                   gaits=gaits)
    env.reset(seed=0)
    out = []
    for action in plan:
        obs, r, term, trunc, info = env.step(action)
        assert not (term or trunc) and np.all(np.isfinite(obs))
        out.append(info | {"reward": r})
    return out


def _steady(infos: list[dict]) -> tuple[float, float]:
    """(speed [m/s], reward per metre) over the strides given."""
    dx = sum(i["forward_speed"] * i["gait"]["period"] for i in infos)
    t = sum(i["gait"]["period"] for i in infos)
    return dx / t, sum(i["reward"] for i in infos) / dx


def test_each_ground_has_its_own_best_gait_and_wrong_gaits_swim():
    """SandBot in kind (Li et al. 2009): the firm-ground runner swims slowly on sand and mud
    (at least 3x slower than the walkers there, never ended), and among run, fast and
    allround each of firm ground, sand and mud has a different best (reward per metre)."""
    gaits = ["run", "fast", "allround"]
    table = {}
    for ground in ("k30000", "sand", "mud"):
        for i, g in enumerate(gaits):
            table[ground, g] = _steady(_walk(ground, gaits, [i] * 16)[6:])
    best = {gr: max(gaits, key=lambda g: table[gr, g][1]) for gr in ("k30000", "sand", "mud")}
    assert best == {"k30000": "run", "sand": "fast", "mud": "allround"}
    for ground in ("sand", "mud"):
        assert table[ground, "run"][0] * 3 < table[ground, best[ground]][0]


@pytest.mark.parametrize("ground, best", [("sand", "fast"), ("mud", "allround")])
def test_switching_out_of_the_slow_regime_walks_within_3_strides(ground, best):
    infos = _walk(ground, ["run", best], [0] * 10 + [1] * 8)
    swimming = infos[9]["forward_speed"]
    steady, _ = _steady(infos[-3:])
    assert swimming * 3 < steady
    assert infos[12]["forward_speed"] > 0.9 * steady  # the third stride after the switch


def test_out_of_distribution_tracks_are_short_unseen_grounds_that_walk():
    import math

    from rhex_gym.env import BipedRHexEnv
    from rhex_gym.world.grounds import GROUNDS, ground_name
    from rhex_gym.world.track import ood_track

    names = set()
    for k in range(5):
        track = ood_track(k)
        assert ood_track(k) == track  # reproducible by index
        assert 10 <= len(track.segments) <= 20
        for seg in track.segments:
            assert 1.0 <= seg.length <= 3.0
            names.add(ground_name(seg))
            if seg.bearing is None and seg.friction is None:
                assert 5000.0 <= seg.stiffness <= 30000.0
            elif seg.bearing is not None:
                assert GROUNDS["sand"]["bearing"] <= seg.bearing <= GROUNDS["mud"]["bearing"]
            else:
                assert 0.1 <= seg.friction <= 0.3
    assert names == {"custom"}  # none of them is a library ground
    env = BipedRHexEnv(track=ood_track(0))
    obs, _ = env.reset(seed=0)
    for _ in range(10):
        obs, rew, term, trunc, _ = env.step(0)
        assert math.isfinite(rew) and not term
