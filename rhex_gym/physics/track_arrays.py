"""The tracks of N robots as padded arrays: the ground look-ups of the stride kernel and of the
vector env's ``info`` and privileged observation."""

from __future__ import annotations

import math

import numpy as np

from ..world.grounds import ground_name, privileged_values
from ..world.track import GROUND_INFO_FIELDS, Track

INF = math.inf
N_LAW = 7  # (k_g, mu_g, mu_c, F_b, k_z, k_x, c), Segment.contact_law()
TERRAIN_FIELDS = GROUND_INFO_FIELDS  # Segment.ground_info()


class TrackArrays:
    """The tracks of N robots as padded arrays, for vectorised ground look-ups.

    ``ends`` (N, S) segment ends [m] (padded with inf), ``laws`` (N, S, 7) contact laws,
    ``ground`` (N, S, 4) the privileged observation of each segment, ``fields`` (7, N, S) its
    ``TERRAIN_FIELDS`` (``Segment.ground_info``, one table per field), ``names`` (N, S) its
    library name (``grounds.ground_name``), ``belly_lo``/``belly_hi`` (N, S) the open intervals
    of body x over which the belly is over penetrable ground (``Track.penetrable_near``;
    padding never contains x).
    """

    def __init__(self, n: int, reach: float | np.ndarray):
        self.n = n
        self.reach = np.broadcast_to(np.asarray(reach, np.float64), (n,)).copy()  # belly
        # half-length of each robot [m]
        self.tracks: list[Track | None] = [None] * n
        self._alloc(1)

    def _alloc(self, s: int) -> None:
        n = self.n
        old = getattr(self, "ends", None)
        self.capacity = s
        self.ends = np.full((n, s), INF)
        self.last = np.zeros(n, np.int64)
        self.laws = np.zeros((n, s, N_LAW))
        self.ground = np.zeros((n, s, 4))
        self.fields = np.full((len(TERRAIN_FIELDS), n, s), np.nan)
        self.names = np.full((n, s), "custom", object)  # grounds.ground_name of each
        self.length = np.zeros(n)
        self.belly_lo = np.full((n, s), INF)
        self.belly_hi = np.full((n, s), -INF)
        if old is not None:
            for i, t in enumerate(self.tracks):
                if t is not None:
                    self._fill(i, t)

    def set_reach(self, i: int, reach: float) -> None:
        """Robot i's belly half-length [m]; its track's belly intervals again."""
        if reach == self.reach[i]:
            return
        self.reach[i] = reach
        track, self.tracks[i] = self.tracks[i], None
        if track is not None:
            self.set(i, track)

    def set(self, i: int, track: Track) -> None:
        """Robot i's track."""
        if self.tracks[i] is track:
            return
        self.tracks[i] = track
        if len(track.segments) > self.capacity:
            self._alloc(max(len(track.segments), 2 * self.capacity))
        else:
            self._fill(i, track)

    def _fill(self, i: int, track: Track) -> None:
        s = len(track.segments)
        self.ends[i] = INF
        self.ends[i, :s] = track.ends
        self.last[i] = s - 1
        self.length[i] = track.length
        self.belly_lo[i], self.belly_hi[i] = INF, -INF
        for k, (seg, lo, hi) in enumerate(zip(track.segments, track.starts, track.ends,
                                              strict=True)):
            self.laws[i, k] = seg.contact_law()
            self.fields[:, i, k] = list(seg.ground_info().values())
            self.names[i, k] = ground_name(seg)
            self.ground[i, k] = privileged_values(seg)
            if seg.penetrable:
                reach = float(self.reach[i])
                self.belly_lo[i, k] = -INF if k == 0 else lo - reach
                self.belly_hi[i, k] = INF if k == s - 1 else hi + reach

    def segment_index(self, rows: np.ndarray, x: np.ndarray) -> np.ndarray:
        """``Track.segment_index`` of x [m] on the tracks of ``rows``."""
        idx = np.count_nonzero(self.ends[rows] <= x[:, None], axis=1)
        return np.minimum(idx, self.last[rows])

    def segment_under(self, x: np.ndarray) -> np.ndarray:
        """The segment index under x [m] of every robot (a non-finite x reads the first
        segment), for reading several tables at one position: ``Track.segment_index`` of
        each robot's track (every robot has one)."""
        return np.array([t.segment_index(v if math.isfinite(v) else 0.0)
                         for t, v in zip(self.tracks, x.tolist(), strict=True)], np.intp)

    def at(self, table: np.ndarray, x: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """Rows of ``table`` (``laws``, ``ground`` or ``names``) of the segment under x
        [m] of each robot of ``rows`` (None: every robot); a non-finite x reads the first
        segment."""
        rows = np.arange(self.n) if rows is None else rows
        x = np.where(np.isfinite(x), x, 0.0)
        return table[rows, self.segment_index(rows, x)]
