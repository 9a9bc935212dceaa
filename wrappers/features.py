"""The per-stride numbers the classifier computes before its logic, for many strides at once.

``TerrainClassifier.update(stride, features)`` takes a ``StrideFeatures`` in place of its own
computation of them. ``batch_features`` computes them for a group of strides with the same
number of samples (the vector env's sub-envs of one gait) in a few numpy calls, where each
stride on its own costs some 30 calls of a few microseconds' overhead each. Every number is the
same, bit for bit, as the classifier's own (``tests/test_features.py``), so the labels are too.
"""

from __future__ import annotations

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


@dataclass(slots=True)
class StrideFeatures:
    """One stride's ``marker`` (k, 4) (``resample_bins`` of ``markers.stride_errors``),
    Poincare ``sample`` (4,) over ``window`` samples, noise estimate ``sigma`` [rad]
    (``poincare.noise_from_errors``); and, optionally, the Eq. 9 ``scores`` of ``marker``
    against ``entries`` (the (M, k, 4) markers a template matcher holds, used only if the
    classifier's are that very array); ``key``, the stride's ``table.gait_key``, when known.
    """

    marker: np.ndarray
    sample: np.ndarray
    sigma: float
    window: int = DEFAULT_WINDOW
    scores: np.ndarray | None = None
    entries: np.ndarray | None = None
    key: tuple | None = None


def batch_features(strides: Sequence[Mapping[str, np.ndarray]], k: int,
                   window: int = DEFAULT_WINDOW, entries: np.ndarray | None = None,
                   key: tuple | None = None) -> list[StrideFeatures]:
    """``StrideFeatures`` of strides with as many samples each (K = ``k`` marker bins), with
    the Eq. 9 scores against ``entries`` when given (and ``key``, their gait's, if one).

    Strides that are columns of one ``StrideTrace.block`` (the vector env's traces of one
    gait) are read from that block; others are first copied side by side."""
    if not strides:
        return []
    lengths = {len(s["hip_angle"]) for s in strides}
    if len(lengths) != 1:
        raise ValueError(f"batch_features: the strides must have as many samples each, got "
                         f"{sorted(lengths)}")
    blocks = [getattr(s, "block", None) for s in strides]
    shared = blocks[0] is not None and all(b is not None and b[0] is blocks[0][0]
                                           for b in blocks)
    out = []
    for lo in range(0, len(strides), CHUNK):
        part = list(strides[lo:lo + CHUNK])
        if shared:
            cols = np.array([b[1] for b in blocks[lo:lo + CHUNK]])
            errors = block_errors(blocks[0][0], _as_slice(cols))
        else:
            errors = stride_errors_batch(part)
        markers = resample_bins_batch(errors, k)
        samples = poincare_from_errors_batch(errors, window)
        sigmas = noise_from_errors_batch(errors).tolist()
        scores = marker_distances_batch(markers, entries) if entries is not None else None
        out += [StrideFeatures(markers[g], samples[g], sigmas[g], window,
                               None if scores is None else scores[g], entries, key)
                for g in range(len(part))]
    return out


def _as_slice(cols: np.ndarray) -> np.ndarray | slice:
    """A run of consecutive columns as a slice (read without a gather)."""
    if len(cols) and cols[-1] - cols[0] + 1 == len(cols) and (np.diff(cols) == 1).all():
        return slice(int(cols[0]), int(cols[-1]) + 1)
    return cols
