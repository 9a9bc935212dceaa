"""Stride markers and the distances of the paper (Eqs. 3, 8, 9), pure numpy.

A stride record is the env's ``info["stride"]`` (or the same channels from a robot's log):
arrays ``hip_angle``, ``ref_angle``, ``hip_speed``, ``ref_speed`` of shape (n, 2), sampled
uniformly over one clock period.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping

import numpy as np

DEFAULT_K = 100  # marker samples per stride

MARKER_COLUMNS = ("hip_angle_error_1 [rad]", "hip_angle_error_2 [rad]",
                  "hip_speed_error_1 [rad/s]", "hip_speed_error_2 [rad/s]")


def resample_bins(x: np.ndarray, k: int) -> np.ndarray:
    """Means of x (n, c) over k equal bins of the stride: the uniform resampling of footnote 5
    with a box filter, so that no narrow event (a touchdown) is aliased. A stride with fewer
    samples than bins (n < k) is first upsampled by repeating each sample."""
    x = np.asarray(x, dtype=np.float64)
    n = len(x)
    if k < 1 or n < 1:
        raise ValueError(f"resample_bins: need k >= 1 and at least one sample, got k={k}, n={n}")
    if n < k:
        x = np.repeat(x, -(-k // n), axis=0)
        n = len(x)
    edges, counts = _bins(n, k, x.shape[1:])
    return np.add.reduceat(x, edges, axis=0) / counts


@functools.lru_cache(maxsize=64)
def _bins(n: int, k: int, tail: tuple[int, ...] = ()) -> tuple[np.ndarray, np.ndarray]:
    """(first sample of each of k equal bins of n samples, samples per bin as floats of shape
    (k, *tail): a full array divides faster than a broadcast column, with the same result)."""
    edges = (np.arange(k) * n) // k
    per_bin = np.diff(np.append(edges, n)).astype(np.float64)
    counts = np.ascontiguousarray(np.broadcast_to(per_bin.reshape(k, *([1] * len(tail))),
                                                  (k, *tail)))
    edges.flags.writeable = counts.flags.writeable = False
    return edges, counts


def stride_errors(stride: Mapping[str, np.ndarray]) -> np.ndarray:
    """(n, 4): hip angle errors phi - phi_ref and speed errors dphi - dphi_ref of both legs."""
    out = np.empty((len(stride["hip_angle"]), 4))
    # order="F": numpy then loops down the n samples, not across the 2 columns n times
    np.subtract(stride["hip_angle"], stride["ref_angle"], out=out[:, :2], order="F")
    np.subtract(stride["hip_speed"], stride["ref_speed"], out=out[:, 2:], order="F")
    return out


def stride_marker(stride: Mapping[str, np.ndarray], k: int = DEFAULT_K) -> np.ndarray:
    """The stride marker m = [phi_e(t), dphi_e(t)] of both legs (Eq. 8), resampled to k points:
    shape (k, 4), columns MARKER_COLUMNS."""
    return resample_bins(stride_errors(stride), k)


def poincare_distance(p: np.ndarray, q: np.ndarray) -> float:
    """d_i = ||p_i - p_(i-1)||_2 (Eq. 3)."""
    return float(np.linalg.norm(np.asarray(p, dtype=np.float64) - np.asarray(q, np.float64)))


def marker_distances(marker: np.ndarray, table: np.ndarray) -> np.ndarray:
    """s_j = sum_k ||m(t_k) - m_j(t_k)||_2 (Eq. 9) against every entry of ``table`` (M, k, c)."""
    table, marker = np.asarray(table), np.asarray(marker)
    if table.ndim != 3 or marker.ndim != 2:
        raise ValueError(f"marker_distances: need a (k, c) marker and an (M, k, c) table, got "
                         f"shapes {marker.shape} and {table.shape}")
    diff = table - marker
    if diff.shape[2] != 4 or diff.dtype != np.float64:
        return np.sqrt(np.einsum("mkc,mkc->mk", diff, diff)).sum(axis=1)
    # 4 float columns (a stride marker): the squares summed in einsum's own order,
    # (d0^2 + d2^2) + (d1^2 + d3^2), bit for bit, in 4 ufunc calls (einsum calls its inner
    # loop once per bin, M K times)
    np.multiply(diff, diff, out=diff)
    sq = np.add(diff[:, :, 0], diff[:, :, 2])
    sq += np.add(diff[:, :, 1], diff[:, :, 3], out=diff[:, :, 1])
    return np.add.reduce(np.sqrt(sq, out=sq), axis=1)


def sample_period(stride: Mapping[str, np.ndarray]) -> float:
    """Trace sampling period T [s]."""
    t = np.asarray(stride["t"])
    return float(t[1] - t[0])


def add_sensor_noise(stride: Mapping[str, np.ndarray], sigma: float,
                     rng: np.random.Generator) -> dict[str, np.ndarray]:
    """A copy of ``stride`` as seen through noisy hip encoders.

    Noise model: zero-mean Gaussian noise of ``sigma`` rad, independent per sample and leg, on
    every hip-angle reading (the n samples and the end-of-stride reading). Hip speeds are encoder
    differences over one sample period T, so they carry the matching noise
    (nu_(k+1) - nu_k) / T (standard deviation sigma sqrt(2) / T, correlated between neighbours).
    """
    if not (np.isfinite(sigma) and sigma >= 0):
        raise ValueError(f"add_sensor_noise: sigma must be a finite number >= 0, got {sigma!r}")
    out = dict(stride)
    angle = np.asarray(stride["hip_angle"], dtype=np.float64)
    nu = rng.normal(0.0, sigma, size=(len(angle) + 1, angle.shape[1])) if sigma > 0 else \
        np.zeros((len(angle) + 1, angle.shape[1]))
    out["hip_angle"] = angle + nu[:-1]
    out["end_angle"] = np.asarray(stride["end_angle"], dtype=np.float64) + nu[-1]
    out["hip_speed"] = np.asarray(stride["hip_speed"], dtype=np.float64) + \
        np.diff(nu, axis=0) / sample_period(stride)
    return out


def marker_noise(rng: np.random.Generator, n: int, k: int, sigma: float, period: float,
                 size: int) -> np.ndarray:
    """``size`` draws (size, k, 4) of the marker error that ``add_sensor_noise`` causes, without
    a trace: bin means of the angle noise and of its differences (used to train matchers)."""
    nu = rng.normal(0.0, sigma, size=(size, n + 1, 2))
    edges = (np.arange(k) * n) // k
    counts = np.diff(np.append(edges, n))[None, :, None]
    angle = np.add.reduceat(nu[:, :-1], edges, axis=1) / counts
    ends = np.append(edges, n)
    speed = (nu[:, ends[1:]] - nu[:, ends[:-1]]) / (counts * period)
    return np.concatenate([angle, speed], axis=2)
