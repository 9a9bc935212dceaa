"""The per-stride numbers the classifier computes before its logic, for many strides at once.

``TerrainClassifier.update(stride, features)`` takes a ``StrideFeatures`` in place of its own
computation of them. ``batch_features`` computes them for a group of strides with the same
number of samples (the vector env's sub-envs of one gait) in a few numpy calls, where each
stride on its own costs some 30 calls of a few microseconds' overhead each. Every number is the
same, bit for bit, as the classifier's own (``tests/test_features.py``), so the labels are too.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .markers import (
    block_errors,
    marker_distances_batch,
    resample_bins_batch,
    stride_errors_batch,
)
from .poincare import DEFAULT_WINDOW, noise_from_errors_batch, poincare_from_errors_batch

CHUNK = 64  # strides per batch: the working arrays stay in the cache (about 1.2 MB)
EQ9_CHUNK = 16  # markers per Eq. 9 call: its (G, M, 4, k) differences stay in the cache


@dataclass(slots=True)
class StrideFeatures:
    """One stride's ``marker`` (k, 4) (``resample_bins`` of ``markers.stride_errors``),
    Poincare ``sample`` (4,) over ``window`` samples, noise estimate ``sigma`` [rad]
    (``poincare.noise_from_errors``); and, optionally, the Eq. 9 ``scores`` of ``marker``
    against ``entries`` (the (M, k, 4) markers a template matcher holds, used only if the
    classifier's are that very array), with their stable ``order`` and the template
    matcher's ``margin``; ``key``, the stride's ``table.gait_key``, when known.
    """

    marker: np.ndarray
    sample: np.ndarray
    sigma: float
    window: int = DEFAULT_WINDOW
    scores: np.ndarray | None = None
    entries: np.ndarray | None = None
    key: tuple | None = None
    order: np.ndarray | None = None
    margin: float = math.nan


def batch_features(strides: Sequence[Mapping[str, np.ndarray]], k: int,
                   window: int = DEFAULT_WINDOW, entries: np.ndarray | None = None,
                   key: tuple | None = None) -> list[StrideFeatures]:
    """``StrideFeatures`` of strides with the same number of samples, with ``k`` marker bins,
    and the Eq. 9 scores against ``entries`` when given (and ``key``, their gait's, if one).

    Strides that are columns of one ``StrideTrace.block`` (the vector env's traces of one
    gait) are read from that block; others are first copied side by side."""
    if not strides:
        return []
    lengths = {len(s["hip_angle"]) for s in strides}
    if len(lengths) != 1:
        raise ValueError(f"batch_features: the strides must have as many samples each, got "
                         f"{sorted(lengths)}")
    # runs of strides from one block, read in place; the others in chunks of copies
    runs: list[tuple[object, list[int]]] = []
    for i, s in enumerate(strides):
        block = getattr(s, "block", None)
        owner = block[0] if block is not None else None
        if runs and runs[-1][0] is owner and len(runs[-1][1]) < CHUNK:
            runs[-1][1].append(i)
        else:
            runs.append((owner, [i]))
    out = []
    for owner, members in runs:
        part = [strides[i] for i in members]
        if owner is not None:
            cols = np.array([s.block[1] for s in part])
            errors = block_errors(owner, _as_slice(cols))
        else:
            errors = stride_errors_batch(part)
        markers = resample_bins_batch(errors, k)
        samples = poincare_from_errors_batch(errors, window)
        sigmas = noise_from_errors_batch(errors).tolist()
        if entries is None:
            out += [StrideFeatures(markers[g], samples[g], sigmas[g], window, key=key)
                    for g in range(len(part))]
            continue
        scores = np.concatenate([marker_distances_batch(markers[i:i + EQ9_CHUNK], entries)
                                 for i in range(0, len(part), EQ9_CHUNK)])
        order, margins = scores_order_margin(scores)
        out += [StrideFeatures(markers[g], samples[g], sigmas[g], window, scores[g], entries,
                               key, order[g], margins[g]) for g in range(len(part))]
    return out


def scores_order_margin(scores: np.ndarray) -> tuple[np.ndarray, list[float]]:
    """Per row of Eq. 9 ``scores`` (G, M): the stable argsort and
    ``matchers.distance_margin``, the same arithmetic."""
    order = np.argsort(scores, axis=1, kind="stable")
    if scores.shape[1] < 2:
        return order, [1.0] * len(scores)
    a = np.take_along_axis(scores, order[:, 0:1], axis=1)[:, 0]
    b = np.take_along_axis(scores, order[:, 1:2], axis=1)[:, 0]
    with np.errstate(all="ignore"):
        margin = np.where(b > 0, (b - a) / b, 0.0)
    return order, margin.tolist()


def _as_slice(cols: np.ndarray) -> np.ndarray | slice:
    """A run of consecutive columns as a slice (read without a gather)."""
    if len(cols) and cols[-1] - cols[0] + 1 == len(cols) and (np.diff(cols) == 1).all():
        return slice(int(cols[0]), int(cols[-1]) + 1)
    return cols
