import numpy as np
import pytest

from tests.synthetic import make_stride, shape
from wrappers.core.markers import (
    add_sensor_noise,
    marker_distances,
    marker_noise,
    poincare_distance,
    resample_bins,
    stride_marker,
)


def test_resample_bins_are_exact_means():
    x = np.arange(12, dtype=float).reshape(6, 2)
    assert np.array_equal(resample_bins(x, 3), [[1, 2], [5, 6], [9, 10]])
    y = np.arange(7, dtype=float)[:, None]
    assert np.allclose(resample_bins(y, 3)[:, 0], [0.5, 2.5, 5.0])  # bins of 2, 2, 3
    assert np.allclose(resample_bins(x, 12)[::2], x)  # fewer samples than bins: upsampled
    with pytest.raises(ValueError, match="at least one sample"):
        resample_bins(x[:0], 3)


def test_marker_of_a_stride_is_its_errors_binned():
    e = shape(1.0)
    m = stride_marker(make_stride(e), k=100)
    assert m.shape == (100, 4)
    assert np.allclose(m, resample_bins(e, 100))


def test_eq9_distance():
    a = np.zeros((10, 4))
    table = np.stack([a, a + np.array([3.0, 4.0, 0, 0]), a + 1.0])
    s = marker_distances(a, table)
    assert np.allclose(s, [0.0, 50.0, 20.0])  # 10 samples x ||(3, 4)|| = 50; x 2 = 20
    assert poincare_distance([1.0, 2.0], [4.0, 6.0]) == 5.0


def test_sensor_noise_model_on_angles_and_speeds():
    rng = np.random.default_rng(0)
    stride = make_stride(np.zeros((600, 4)))
    noisy = add_sensor_noise(stride, 0.002, rng)
    da = noisy["hip_angle"] - stride["hip_angle"]
    ds = noisy["hip_speed"] - stride["hip_speed"]
    assert da.std() == pytest.approx(0.002, rel=0.1)
    assert ds.std() == pytest.approx(0.002 * np.sqrt(2) / 0.001, rel=0.1)  # differenced
    # speed noise is the difference of the angle noise, including the end reading
    nu = np.vstack([da, noisy["end_angle"] - stride["end_angle"]])
    assert np.allclose(ds, np.diff(nu, axis=0) / 0.001)
    assert add_sensor_noise(stride, 0.0, rng)["hip_angle"] is not None
    with pytest.raises(ValueError, match="sigma"):
        add_sensor_noise(stride, -1.0, rng)


def test_marker_noise_matches_trace_noise_statistics():
    rng = np.random.default_rng(1)
    stride = make_stride(np.zeros((600, 4)))
    via_trace = np.array([stride_marker(add_sensor_noise(stride, 0.003, rng), 50)
                          for _ in range(300)])
    direct = marker_noise(rng, 600, 50, 0.003, 0.001, 300)
    for c in range(4):
        assert direct[:, :, c].std() == pytest.approx(via_trace[:, :, c].std(), rel=0.1)


def test_eq9_distance_is_its_definition_and_the_same_for_any_channel_count():
    rng = np.random.default_rng(3)
    for c in (4, 3):
        table = rng.normal(size=(6, 50, c)) * 10.0 ** rng.uniform(-3, 1, size=c)
        marker = table[2] + rng.normal(size=(50, c)) * 0.01
        expected = np.linalg.norm(table - marker[None], axis=2).sum(axis=1)
        assert np.allclose(marker_distances(marker, table), expected, rtol=1e-12, atol=0.0)
    # 4 channels take a path of their own: it sums the squares as the einsum of the others
    table4 = rng.normal(size=(5, 40, 4))
    marker4 = rng.normal(size=(40, 4))
    diff = table4 - marker4[None]
    assert np.array_equal(marker_distances(marker4, table4),
                          np.sqrt(np.einsum("mkc,mkc->mk", diff, diff)).sum(axis=1))
    with pytest.raises(ValueError, match=r"\(k, c\) marker and an \(M, k, c\) table"):
        marker_distances(marker4.ravel(), table4)
