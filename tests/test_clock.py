import math

import numpy as np
import pytest

from rhex_gym.physics.motor import electrical_power, hip_torque, torque_limits
from rhex_gym.world.gait import Gait, clock_arrays, clock_reference
from rhex_gym.world.gaits import GAIT_LIBRARY, continuous_from_gait, gait_from_continuous, library
from rhex_gym.world.params import RobotParams


@pytest.mark.parametrize("gait", list(GAIT_LIBRARY.values()))
def test_table_matches_clock_and_tripods_half_period_apart(gait):
    dt = 0.0005
    table = clock_arrays(gait, dt, 2)
    n = table.n_substeps
    assert n * dt == pytest.approx(gait.period, abs=2 * dt)
    # substep i holds the reference angle at (i + 1) dt and the speed over [i dt, (i + 1) dt]
    for i in (0, 17, n // 3, n - 1):
        ref, _ = clock_reference((i + 1) * dt, gait)
        _, speed = clock_reference((i + 0.5) * dt, gait)
        assert math.remainder(table.angle[i, 0] - ref, 2 * math.pi) == pytest.approx(0, abs=1e-9)
        assert table.speed[i, 0] == pytest.approx(speed)
        ref2, _ = clock_reference((i + 1) * dt + n * dt / 2, gait)  # second tripod: t_c/2 later
        _, speed2 = clock_reference((i + 0.5) * dt + n * dt / 2, gait)
        assert table.speed[i, 1] == pytest.approx(speed2)
        assert math.remainder(table.angle[i, 1] - ref2, 2 * math.pi) == pytest.approx(0, abs=1e-9)
    # the substep ending at the phase switch still runs at the stance rate, the next one not
    n_stance = round(gait.stance_time / dt)
    assert table.speed[n_stance - 1, 0] == pytest.approx(gait.stance_rate, rel=0.01)
    assert table.speed[n_stance, 0] == pytest.approx(gait.recirculation_rate, rel=0.01)
    # one revolution per stride, continuous and increasing at the sample times
    for leg in range(2):
        turn = table.sample_angle[leg, -1] - table.sample_angle[leg, 0]
        assert turn == pytest.approx(2 * math.pi)
        assert np.all(np.diff(table.sample_angle[leg]) > 0)
    assert table.sample_angle[0, 0] == pytest.approx(gait.offset - gait.sweep / 2)
    assert table.sample_angle.shape == (2, n // 2 + 1)  # a trace sample every 2 substeps


def test_clock_rates():
    g = Gait(0.6, 0.6, 0.9, 0.0)
    assert g.stance_rate == pytest.approx(0.9 / 0.36)
    assert g.recirculation_rate == pytest.approx((2 * math.pi - 0.9) / 0.24)
    a, _ = clock_reference(0.36 - 1e-9, g)
    b, _ = clock_reference(0.36 + 1e-9, g)
    assert a == pytest.approx(b, abs=1e-6)  # continuous at the phase switch


@pytest.mark.parametrize("field, value", [("period", 0.0), ("duty", 1.2), ("sweep", -0.1),
                                          ("offset", math.nan), ("period", "fast")])
def test_invalid_gait(field, value):
    kwargs = {"period": 0.6, "duty": 0.6, "sweep": 0.9, "offset": 0.0, field: value}
    with pytest.raises(ValueError, match=f"Gait.{field}"):
        Gait(**kwargs)


def test_library_names():
    assert [n for n, _ in library(["slow", "default"])] == ["slow", "default"]
    with pytest.raises(ValueError, match="unknown gait name 'sprint'"):
        library(["default", "sprint"])
    with pytest.raises(ValueError, match="at least one"):
        library([])


def test_continuous_mapping_covers_documented_ranges():
    lo = gait_from_continuous(np.full(4, -1.0))
    hi = gait_from_continuous(np.full(4, 1.0))
    assert (lo.period, lo.duty, lo.sweep, lo.offset) == pytest.approx((0.4, 0.55, 0.6, -0.2))
    assert (hi.period, hi.duty, hi.sweep, hi.offset) == pytest.approx((1.0, 0.75, 1.5, 0.2))


def test_every_library_gait_is_a_continuous_action_and_the_box_is_their_hull():
    actions = {name: continuous_from_gait(g) for name, g in GAIT_LIBRARY.items()}
    for name, a in actions.items():
        assert a.dtype == np.float32 and np.all(np.abs(a) <= 1.0), name
        back = gait_from_continuous(a).as_array()
        np.testing.assert_allclose(back, GAIT_LIBRARY[name].as_array(), atol=1e-6)
    stacked = np.stack(list(actions.values()))
    # each range is tight: its ends are library values (phi_0 is +-0.1 in the library: the
    # offset range is wider on purpose, so only t_c, duty and phi_s are checked)
    assert np.allclose(stacked[:, :3].min(0), -1.0) and np.allclose(stacked[:, :3].max(0), 1.0)
    with pytest.raises(ValueError, match="'sweep' = 2.0 rad is outside"):
        continuous_from_gait(Gait(0.5, 0.6, 2.0, 0.0))
    with pytest.raises(ValueError, match=r"'period' = 0.39 s is outside the continuous range"):
        continuous_from_gait(Gait(0.39, 0.6, 0.9, 0.0))
    # the corners of the box are the ends of [-1, 1] exactly, and a mid-range value is 0
    assert continuous_from_gait(Gait(1.0, 0.75, 1.5, 0.2)).tolist() == [1.0, 1.0, 1.0, 1.0]
    assert continuous_from_gait(Gait(0.4, 0.55, 0.6, -0.2)).tolist() == [-1.0, -1.0, -1.0, -1.0]
    np.testing.assert_allclose(continuous_from_gait(Gait(0.7, 0.65, 1.05, 0.0)), 0.0, atol=1e-6)


def test_motor_envelope():
    r = RobotParams()
    assert torque_limits(0.0, r) == (-6.0, 6.0)
    assert torque_limits(r.no_load_speed, r) == (-12.0, 0.0)
    assert hip_torque(-10.0, 0.0, 0.0, r) == 6.0  # saturates at stall
    assert hip_torque(0.01, 0.0, 0.0, r) == pytest.approx(-0.2)
    # winding loss: at stall all electrical power is heat, tau_stall^2 R / k^2 = tau_stall w_nl
    assert electrical_power(6.0, 0.0, r) == pytest.approx(6.0 * 31.0)
    # at no load the mechanical output equals the input minus nothing: P = tau w with tau = 0
    assert electrical_power(0.0, 31.0, r) == 0.0


def test_a_clock_box_maps_the_action_onto_its_ranges_and_refuses_bad_boxes():
    from rhex_gym.world.gaits import CONTINUOUS_RANGES, WIDE_CLOCK_BOX, check_clock_box

    assert check_clock_box(None) == CONTINUOUS_RANGES
    wide = check_clock_box(WIDE_CLOCK_BOX)
    assert [(lo, hi) for _, lo, hi, _ in wide] == list(WIDE_CLOCK_BOX.values())
    part = check_clock_box({"sweep": (0.5, 1.7)})  # the other fields keep the default box
    assert part[2][1:3] == (0.5, 1.7) and part[0] == CONTINUOUS_RANGES[0]
    g = gait_from_continuous(np.array([-1.0, -1.0, 1.0, 1.0]), wide)
    assert (g.period, g.duty, g.sweep, g.offset) == (0.35, 0.45, 1.65, 0.30)
    clock = Gait(0.36, 0.47, 1.6, 0.25)  # outside the default box, inside the wide one
    back = gait_from_continuous(continuous_from_gait(clock, wide), wide)
    assert np.allclose([back.period, back.duty, back.sweep, back.offset],
                       [0.36, 0.47, 1.6, 0.25], atol=1e-6)
    with pytest.raises(ValueError, match="'period'"):  # the first field outside the box
        continuous_from_gait(clock)
    for bad, field in (({"period": (1.0, 0.4)}, "period"), ({"duty": 0.5}, "duty"),
                       ({"sweep": (0.5, 9.0)}, "sweep"), ({"tempo": (1, 2)}, "tempo"),
                       ({"offset": (float("nan"), 0.1)}, "offset"), ([1, 2], "mapping")):
        with pytest.raises(ValueError, match=field):
            check_clock_box(bad)


def test_an_env_with_a_wider_clock_box_plays_its_clocks_and_the_label_refuses_the_v2_model():
    import warnings

    import gymnasium as gym

    import rhex_gym  # noqa: F401
    from rhex_gym.world.gaits import WIDE_CLOCK_BOX
    from wrappers import TerrainLabelObservation
    from wrappers.core.table import TableError

    env = gym.make("rhex_gym:BipedRHex-v2", action_mode="continuous", track="mixed",
                   clock_box=WIDE_CLOCK_BOX)
    env.reset(seed=0)
    info = env.step(np.array([-1.0, -1.0, 1.0, 1.0], np.float32))[4]
    assert np.allclose([info["gait"][k] for k in ("period", "duty", "sweep", "offset")],
                       [0.35, 0.45, 1.65, 0.30], atol=1e-6)
    with pytest.raises(ValueError, match="action_mode='continuous'"):
        gym.make("rhex_gym:BipedRHex-v2", clock_box=WIDE_CLOCK_BOX)
    with pytest.raises(TableError, match="action_box"):
        TerrainLabelObservation(env, clock_model=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert TerrainLabelObservation(env).clock_label is None  # the default: warned, none
    assert any("action_box" in str(w.message) for w in caught)


@pytest.mark.parametrize("every", [1, 2, 3])
def test_the_table_is_the_clock_at_each_substep_and_sample_bit_for_bit(every):
    """clock_arrays evaluates the reference once per tripod over k = 0 .. n and reads the
    samples out of it: the same numbers as the reference evaluated at the sample times alone."""
    from rhex_gym.world.gait import GAIT_BOUNDS, TWO_PI, _reference

    rng = np.random.default_rng(every)
    gaits = list(GAIT_LIBRARY.values()) + [
        Gait(*[float(rng.uniform(lo, hi)) for lo, hi in GAIT_BOUNDS.values()]) for _ in range(40)]
    for gait in gaits:
        dt = 0.0005 if gait.period < 2.0 else 0.002
        table = clock_arrays(gait, dt, every)
        n = table.n_substeps
        n_stance = min(n - 1, max(1, round(gait.stance_time / dt)))
        ks = np.arange(0, n + 1, every)
        for j, shift in enumerate((0, n // 2)):
            ang, spd = _reference(np.arange(1, n + 1), n, n_stance, dt, gait, shift)
            assert np.array_equal(table.angle[:, j], (ang + math.pi) % TWO_PI - math.pi)
            assert np.array_equal(table.speed[:, j], spd)
            assert np.array_equal(table.sample_ref[:, j],
                                  _reference(ks, n, n_stance, dt, gait, shift)[0])
        assert np.array_equal(table.phase, ks[:-1] / n)
        assert table.sample_ref.flags.c_contiguous and table.angle.flags.c_contiguous
