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


def resample_bins_batch(x: np.ndarray, k: int) -> np.ndarray:
    """``resample_bins`` of each stride of x (n, c, M) (stride g: x[:, :, g]), bit for bit:
    (M, k, c).

    Each bin's sum is numpy's own reduction order (``_pairwise``), done for all strides and all
    bins of one width at once: a few calls over whole rows of samples, where
    ``np.add.reduceat`` loops over bins and columns."""
    n, c, m = x.shape
    if k < 1 or n < 1:
        raise ValueError(f"resample_bins: need k >= 1 and at least one sample, got k={k}, n={n}")
    x = np.asarray(x, np.float64)
    if n < k:
        x = np.repeat(x, -(-k // n), axis=0)
        n = len(x)
    edges, counts = _bins(n, k, (c,))
    if n % k == 0:  # bins of one width: each term is a strided view, no gather
        w = n // k
        view = x.reshape(k, w, c, m)
        rest = [view[:, j] for j in range(1, w)]
        sums = view[:, 0] + _pairwise(rest) if rest else view[:, 0].copy()
    else:
        sums = np.empty((k, c, m))
        widths = counts[:, 0].astype(np.int64)
        for w in np.unique(widths).tolist():
            rows = np.flatnonzero(widths == w)
            first = edges[rows]
            rest = [x[first + j] for j in range(1, w)]
            sums[rows] = x[first] + _pairwise(rest) if rest else x[first]
    return np.divide(sums.transpose(2, 0, 1), counts, out=np.empty((m, k, c)))


def _pairwise(parts: list[np.ndarray]) -> np.ndarray:
    """parts[0] + ... + parts[-1] (elementwise) in the order of numpy's pairwise summation of
    a reduction (``DOUBLE_pairwise_sum``): below 8 terms one by one; up to 128, eight running
    sums combined as a tree, then the remainder; beyond, the two halves (at a multiple of 8)."""
    n = len(parts)
    if n < 8:
        out = parts[0].copy()
        for p in parts[1:]:
            out += p
        return out
    if n > 128:
        half = n // 2
        half -= half % 8
        return _pairwise(parts[:half]) + _pairwise(parts[half:])
    r = [parts[j].copy() for j in range(8)]
    i = 8
    while i < n - n % 8:
        for j in range(8):
            r[j] += parts[i + j]
        i += 8
    out = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    for p in parts[i:]:
        out += p
    return out


def stride_errors(stride: Mapping[str, np.ndarray]) -> np.ndarray:
    """(n, 4): hip angle errors phi - phi_ref and speed errors dphi - dphi_ref of both legs."""
    out = np.empty((len(stride["hip_angle"]), 4))
    # order="F": numpy then loops down the n samples, not across the 2 columns n times
    np.subtract(stride["hip_angle"], stride["ref_angle"], out=out[:, :2], order="F")
    np.subtract(stride["hip_speed"], stride["ref_speed"], out=out[:, 2:], order="F")
    return out


def stride_errors_batch(strides: list[Mapping[str, np.ndarray]]) -> np.ndarray:
    """``stride_errors`` of strides with as many samples each, side by side: (n, 4, M)
    (stride g's errors are out[:, :, g])."""
    out = np.empty((len(strides[0]["hip_angle"]), 4, len(strides)))
    for cols, key, ref in ((slice(0, 2), "hip_angle", "ref_angle"),
                           (slice(2, 4), "hip_speed", "ref_speed")):
        part = np.stack([s[key] for s in strides], axis=2)
        if all(s[ref] is strides[0][ref] for s in strides):  # one clock: one reference
            np.subtract(part, strides[0][ref][:, :, None], out=out[:, cols])
        else:
            np.subtract(part, np.stack([s[ref] for s in strides], axis=2), out=out[:, cols])
    return out


def block_errors(block, columns: np.ndarray | slice) -> np.ndarray:
    """``stride_errors_batch`` of the strides ``columns`` of a ``StrideTrace.block`` (its
    ``hip_angle``, ``hip_speed`` (n, 2, G) and ``ref_angle``, ``ref_speed`` (n, 2)): the same
    subtractions, with no copy of the strides first."""
    angle, speed = block.hip_angle[:, :, columns], block.hip_speed[:, :, columns]
    out = np.empty((angle.shape[0], 4, angle.shape[2]))
    np.subtract(angle, block.ref_angle[:, :, None], out=out[:, 0:2])
    np.subtract(speed, block.ref_speed[:, :, None], out=out[:, 2:4])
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


def marker_distances_batch(markers: np.ndarray, table: np.ndarray) -> np.ndarray:
    """``marker_distances`` of each of ``markers`` (G, k, 4) against ``table`` (M, k, 4), bit
    for bit: (G, M). The squares are summed from (G, M, 4, k) views, so that each call runs
    along the k bins and the sum of the bins is a contiguous reduction, as in
    ``marker_distances``."""
    markers, table = np.asarray(markers, np.float64), np.asarray(table, np.float64)
    if markers.ndim != 3 or table.ndim != 3 or markers.shape[2] != 4 or table.shape[2] != 4:
        raise ValueError(f"marker_distances_batch: need (G, k, 4) markers and an (M, k, 4) "
                         f"table, got shapes {markers.shape} and {table.shape}")
    diff = table.transpose(0, 2, 1)[None] - markers.transpose(0, 2, 1)[:, None]  # (G, M, 4, k)
    np.multiply(diff, diff, out=diff)
    sq = np.add(diff[:, :, 0], diff[:, :, 2])
    sq += np.add(diff[:, :, 1], diff[:, :, 3], out=diff[:, :, 1])
    return np.add.reduce(np.sqrt(sq, out=sq), axis=2)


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
