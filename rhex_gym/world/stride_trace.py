"""A stride's proprioceptive trace (``info["stride"]``): the record the env hands the
classifier, and the view of many strides of one gait that the vector env shares."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np


class StrideTrace(Mapping):
    """Read-only mapping of a stride's channels (``info["stride"]``).

    Not a dict on purpose: Gymnasium's vector envs stack dict-valued info arrays, which fails
    for strides of different gaits (different lengths); a Mapping is kept as one object per env.

    ``block``: None, or ``(StrideBlock, g)`` when the trace is column g of arrays shared by the
    vector env's strides of one gait, for consumers that read many strides at once
    (``wrappers.core.features``). It is not pickled.
    """

    __slots__ = ("_data", "block")

    def __init__(self, data: dict, block: tuple[StrideBlock, int] | None = None):
        self._data = dict(data)
        self.block = block

    def __getitem__(self, key):
        return self._data[key]

    def __iter__(self):
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __eq__(self, other) -> bool:
        if not isinstance(other, StrideTrace) or set(self._data) != set(other._data):
            return False
        return all(np.array_equal(self._data[k], other._data[k]) for k in self._data)

    __hash__ = None  # mutable arrays inside

    def __repr__(self) -> str:
        return f"StrideTrace({len(self._data['t'])} samples: {', '.join(self._data)})"

    def __getstate__(self):
        return self._data

    def __setstate__(self, state):
        self._data = state
        self.block = None


@dataclass(frozen=True)
class StrideBlock:
    """The channels of G strides of one gait side by side: ``hip_angle``, ``hip_speed``
    (n, 2, G) [rad, rad/s], and the clock's ``ref_angle``, ``ref_speed`` (n, 2) they share;
    ``StrideTrace.block`` names its column."""

    hip_angle: np.ndarray
    hip_speed: np.ndarray
    ref_angle: np.ndarray
    ref_speed: np.ndarray
