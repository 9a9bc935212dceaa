import math

import numpy as np
import pytest

from tests.synthetic import make_stride, shape, walk
from wrappers.core.markers import add_sensor_noise
from wrappers.core.poincare import (
    SteadyDetector,
    estimate_sensor_noise,
    noise_floor_of_d,
    noise_from_errors,
    poincare_from_trace,
)


def test_converging_sequence_becomes_steady_and_a_jump_is_a_disturbance():
    strides, _ = walk([0.0, 1.0], 12, decay=0.1)
    det = SteadyDetector()
    states = [det.update(s) for s in strides]
    assert math.isinf(states[0].d) and not states[0].steady
    assert all(s.steady for s in states[2:12])
    assert not states[12].steady and states[12].disturbance  # the change of ground
    d_after = [s.d for s in states[12:]]
    assert all(b < a for a, b in zip(d_after, d_after[1:], strict=False))  # monotone decay
    assert any(s.steady for s in states[13:17])


def test_poincare_sample_window():
    e = shape(0.5)
    p = poincare_from_trace(make_stride(e), window=10)
    assert np.allclose(p, e[-10:].mean(axis=0))


def test_noise_estimate_and_threshold_follow_sensor_noise():
    rng = np.random.default_rng(0)
    stride = make_stride(shape(1.0))
    assert estimate_sensor_noise(stride) < 1e-5  # smooth signal: (almost) no noise
    for sigma in (0.001, 0.004):
        est = np.median([estimate_sensor_noise(add_sensor_noise(stride, sigma, rng))
                         for _ in range(20)])
        assert est == pytest.approx(sigma, rel=0.15)
    det = SteadyDetector()
    clean = [det.update(stride) for _ in range(3)]
    assert clean[-1].threshold == 0.01
    det.reset()
    noisy = [det.update(add_sensor_noise(stride, 0.004, rng)) for _ in range(40)]
    assert noisy[-1].threshold > 0.01
    assert np.mean([s.steady for s in noisy[1:]]) > 0.95  # noise alone is not a transient
    assert noise_floor_of_d(0.0, 20, 0.001) == 0.0


def test_noise_estimate_is_the_median_third_difference_of_each_leg():
    rng = np.random.default_rng(1)
    for n in (4, 5, 97, 500):
        errors = np.cumsum(rng.normal(size=(n, 4)), axis=0) * 1e-3
        d3 = np.abs(np.diff(errors[:, :2], n=3, axis=0)).ravel()  # both legs, never across
        upper_median = np.sort(d3)[len(d3) // 2]
        assert noise_from_errors(errors) == pytest.approx(1.4826 * upper_median / math.sqrt(20),
                                                          rel=1e-9)
    one_leg_lost = errors.copy()
    one_leg_lost[:, 0] = np.nan  # half the differences NaN: no median
    assert math.isnan(noise_from_errors(one_leg_lost))
    one_leg = errors[:, :1]
    assert noise_from_errors(one_leg) == pytest.approx(
        1.4826 * np.sort(np.abs(np.diff(one_leg[:, 0], n=3)))[(len(one_leg) - 3) // 2]
        / math.sqrt(20), rel=1e-9)
    with pytest.raises(ValueError, match="at least 4 samples, got 3"):
        noise_from_errors(np.zeros((3, 4)))


def test_invalid_detector_settings():
    with pytest.raises(ValueError, match="base_threshold"):
        SteadyDetector(base_threshold=0.0)
    with pytest.raises(ValueError, match="window"):
        SteadyDetector(window=0)


def _period_2_walk(n: int) -> list[dict]:
    """A period-2 cycle: the error pattern alternates between two shapes, stride after stride."""
    return [make_stride(shape(0.5 + (0.3 if i % 2 else -0.3))) for i in range(n)]


def test_period_2_cycle_is_steady_only_with_max_period_2():
    strides = _period_2_walk(10)
    paper, det = SteadyDetector(), SteadyDetector(max_period=3)
    assert not any(paper.update(s).steady for s in strides)  # Eq. 3 with n = 1 never settles
    states = [det.update(s) for s in strides]
    assert not states[0].steady and not states[1].steady  # no stride two back yet
    assert all(s.steady and s.period == 2 for s in states[2:])
    assert all(s.d > s.threshold for s in states[1:])  # d stays Eq. 3's d_1


def test_period_1_cycle_reports_period_1_and_transients_stay_unsteady():
    strides, _ = walk([0.0, 1.0], 12, decay=0.5)
    det, paper = SteadyDetector(max_period=3), SteadyDetector()
    states = [det.update(s) for s in strides]
    assert [s.steady for s in states] == [paper.update(s).steady for s in strides]
    assert not states[12].steady  # a converging transient is not mistaken for a cycle
    assert all(s.period == (1 if s.steady else 0) for s in states)
    with pytest.raises(ValueError, match="max_period must be an int >= 1, got 0"):
        SteadyDetector(max_period=0)
