"""Physics against physics: limit cycles, momentum and energy, dt convergence, Fig. 5."""

import math

import numpy as np
import pytest

from rhex_gym.physics.sim import BipedSim
from rhex_gym.world.params import GRAVITY, RobotParams, SimParams
from rhex_gym.world.track import (
    RIGID_DAMPING,
    RIGID_STIFFNESS,
    TABLE1_STIFFNESS,
    table1_track,
    uniform_track,
)
from tests.physics_helpers import DEFAULT, run_strides, steady
from wrappers.core.markers import poincare_distance

GROUNDS = [(k, {}) for k in TABLE1_STIFFNESS] + [(RIGID_STIFFNESS, {"damping": RIGID_DAMPING})]


@pytest.mark.parametrize("stiffness, extra", GROUNDS, ids=lambda v: str(v))
def test_limit_cycle_converges_and_one_touchdown_per_leg(stiffness, extra):
    _, strides = run_strides(uniform_track(stiffness, **extra), 41)
    assert len(strides) == 41, "fell or diverged"
    p = [s[2] for s in strides]
    d = np.array([poincare_distance(a, b) for a, b in zip(p[1:], p[:-1], strict=True)])
    first = int(np.argmax(d < 0.01))
    assert d[first] < 0.01 and first < 10, f"d = {d[:12]}"
    assert np.all(d[first:first + 30] < 0.01), f"d left the ball: {d[first:first + 30].max()}"
    for rec, _, _ in strides[2:]:
        assert rec.touchdowns == (1, 1)


def test_default_gait_walks_table1():
    sim, strides = run_strides(table1_track(), 260)
    assert sim.body_x() >= 50.0
    assert not any(r.log.fell or r.log.diverged for r, _, _ in strides)
    n = next(i for i, (r, _, _) in enumerate(strides) if r.x_end >= 50.0) + 1
    assert 180 <= n <= 230  # about 202 strides in docs/design_notes.md's prototype


def _air_sim(robot: RobotParams, dt: float = 0.0005) -> BipedSim:
    sim = BipedSim(robot, SimParams(dt=dt), uniform_track(1e4), DEFAULT)
    sim.body.position = (0.0, 500.0)
    sim.body.velocity = (0.4, 0.0)
    for j, foot in enumerate(sim.feet):  # legs compressed by 1 cm and 2 cm, hips at rest
        foot.position = (0.0, 500.0 - robot.leg_rest_length + 0.01 * (j + 1))
        foot.velocity = (0.4, 0.0)
    return sim


def _internal_energy(sim: BipedSim) -> float:
    """Kinetic energy relative to the centre of mass plus leg-spring energy [J] (gravity is
    uniform, so it does not enter the internal motion)."""
    r = sim.robot
    s = sim.state()
    masses = np.array([r.body_mass, r.foot_mass, r.foot_mass])
    vel = np.vstack([s.body, *s.feet])[:, 2:4]
    rel = vel - masses @ vel / masses.sum()
    e = 0.5 * float(masses @ (rel ** 2).sum(axis=1))
    for foot in s.feet:
        length = math.hypot(*(foot[:2] - s.body[:2]))
        e += 0.5 * r.leg_stiffness * (length - r.leg_rest_length) ** 2
    return e


@pytest.mark.parametrize("gait_name", ["default", "fast", "cautious"])
def test_reset_sample_is_on_the_reference_of_poincare_sample(gait_name):
    """The observation at reset and the one after every stride use the same references: the
    angle errors agree exactly; the speed errors (instantaneous against encoder difference
    over the last sample) agree to within the stride's speed variation over one sample."""
    from rhex_gym.world.gaits import GAIT_LIBRARY

    gait = GAIT_LIBRARY[gait_name]
    sim = BipedSim(RobotParams(), SimParams(), uniform_track(15000.0), gait)
    for _ in range(15):
        rec = sim.run_stride(gait)
    from_trace = sim.poincare_sample(sim.stride_trace(rec))
    now = sim.reset_sample(gait)
    np.testing.assert_allclose(now[:2], from_trace[:2], atol=1e-9)
    assert np.all(np.abs(now[2:] - from_trace[2:]) < 0.3 * np.abs(from_trace[2:]) + 0.5), \
        (now, from_trace)


def test_free_fall_momentum_internal_forces_cancel():
    """In the air, legs and hips are internal: total momentum changes by -M g t exactly."""
    sim = _air_sim(RobotParams())
    r = sim.robot
    masses = np.array([r.body_mass, r.foot_mass, r.foot_mass])

    def momentum():
        s = sim.state()
        return masses @ np.vstack([s.body, *s.feet])[:, 2:4]

    p0 = momentum()
    sim.run_stride(DEFAULT)
    p1 = momentum()
    assert p1[0] == pytest.approx(p0[0], abs=1e-9)
    assert p1[1] - p0[1] == pytest.approx(-r.total_mass * GRAVITY * sim.time, rel=1e-9)


def test_free_leg_oscillation_conserves_energy():
    """No damping, no hip gains: symplectic Euler's energy error is bounded (no drift) and of
    order (omega dt) times the oscillation energy, omega = sqrt(k / M_f)."""
    robot = RobotParams(leg_damping=0.0, hip_kp=0.0, hip_kd=0.0)
    spring_energy = 0.5 * robot.leg_stiffness * (0.01 ** 2 + 0.02 ** 2)
    omega = math.sqrt(robot.leg_stiffness / robot.foot_mass)
    worst = []
    for dt in (0.0005, 0.00025):
        sim = _air_sim(robot, dt)
        e0 = _internal_energy(sim)
        errors = []
        for _ in range(8):
            sim.run_stride(DEFAULT)
            errors.append(abs(_internal_energy(sim) - e0))
        assert max(errors) < omega * dt * spring_energy
        assert max(errors[4:]) < 2.0 * max(errors[:4]) + 1e-3 * spring_energy  # no drift
        worst.append(max(errors))
    assert worst[1] < 0.7 * worst[0]  # first order in dt


def test_dt_convergence_speed_and_marker(capsys):
    """Halving dt: forward speed within 1%; the marker (Eq. 9 relative) reported per ground."""
    rows = []
    for k in TABLE1_STIFFNESS:
        v1, m1 = steady(k, 0.0005)
        v2, m2 = steady(k, 0.00025)
        dv = (v2 - v1) / v1
        eq9 = np.linalg.norm(m2 - m1, axis=1).sum() / np.linalg.norm(m1, axis=1).sum()
        angle = np.linalg.norm(m2[:, :2] - m1[:, :2]) / np.linalg.norm(m1[:, :2])
        rows.append((k, dv, eq9, angle))
        assert abs(dv) < 0.01
        assert angle < 0.03
        assert eq9 < 0.03
    with capsys.disabled():
        print("\n  dt 0.5 -> 0.25 ms:  k [N/m]  speed  marker(Eq.9)  angle-error marker")
        for k, dv, eq9, angle in rows:
            print(f"  {k:>24.0f}  {100 * dv:+.2f}%  {100 * eq9:.2f}%  {100 * angle:.2f}%")


def test_fig5_markers_differ_and_resolution_falls_as_ground_stiffens(capsys):
    markers = {k: steady(k)[1] for k in TABLE1_STIFFNESS}
    ks = list(TABLE1_STIFFNESS)  # stiff to soft
    dist = {(a, b): float(np.linalg.norm(markers[a] - markers[b], axis=1).sum())
            for a in ks for b in ks}
    noise_floor = max(float(np.linalg.norm(steady(k, settle=25)[1] - markers[k], axis=1).sum())
                      for k in ks[:2])
    for a in ks:
        for b in ks:
            if a != b:
                assert dist[a, b] > 100 * noise_floor
    pairs = list(zip(ks[:-1], ks[1:], strict=True))
    # Table I's neighbours are unevenly spaced (15000, 5000, 2000, 3000 N/m apart), so the
    # distance is compared per unit of stiffness change, absolute and relative (log k): both
    # fall as the ground stiffens.
    resolution = [dist[a, b] / abs(a - b) for a, b in pairs]  # marker distance per N/m
    per_log = [dist[a, b] / math.log(a / b) for a, b in pairs]  # per unit of ln k
    assert all(x < y for x, y in zip(resolution, resolution[1:], strict=False)), resolution
    assert all(x < y for x, y in zip(per_log, per_log[1:], strict=False)), per_log
    with capsys.disabled():
        print("\n  Fig. 5 in numbers: Eq. 9 distance between steady markers (K = 100)")
        print("  k [N/m] " + "".join(f"{b:>9.0f}" for b in ks))
        for a in ks:
            print(f"  {a:>7.0f} " + "".join(f"{dist[a, b]:9.2f}" for b in ks))
        print("  neighbours: " + ", ".join(f"{a:.0f}-{b:.0f}: {dist[a, b]:.2f} "
                                           f"({1e3 * r:.2f} per kN/m)"
                                           for (a, b), r in zip(pairs, resolution, strict=True)))
        print("  per unit of ln k: " + ", ".join(f"{a:.0f}-{b:.0f}: {r:.1f}"
                                                 for (a, b), r in zip(pairs, per_log, strict=True)))
