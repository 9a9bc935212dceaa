"""The dynamic-coupling terrain classifier (paper Sections II-B, IV and V), per stride, causal.

Feed it one stride record at a time (``update``); it answers with a ``StrideLabel``: whether
the stride is steady (Eq. 3 on the Poincare sample, ``poincare.SteadyDetector``), the label of
the best-matching table entry (Eq. 9 or the learned matcher) among the entries of the gait in
use, the margin, and a stiffness estimate where entries carry stiffness.

``mode="static"``: a given table (Section IV). ``mode="dynamic"``: start empty (or from a
table) and grow it while walking (Section V, Fig. 7): a run of steady strides whose markers
match no entry of this gait (best distance above the novelty threshold) is collected until the
next transient and then averaged into a new entry. A gait switch by the agent changes r, not e:
the first novel run after a switch is stored as the *current* terrain under the new gait, not
as a new terrain.

Nothing here reads the true terrain. ``gap_fill`` is the paper's offline filling of transients.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .markers import DEFAULT_K, sample_period, stride_marker
from .matchers import interpolate_stiffness, make_matcher
from .poincare import SteadyDetector
from .table import MarkerTable, TableEntry, gait_key

DEFAULT_NOVELTY = 0.5  # novelty: best distance > NOVELTY x the smallest inter-entry distance...
DEFAULT_NOVELTY_FLOOR = 4.0  # ...or, with fewer than two entries, > this many run spreads
MIN_RUN = 4  # steady strides needed before a new entry is made


@dataclass
class StrideLabel:
    """The classifier's answer for one stride."""

    steady: bool
    d: float  # Eq. 3
    threshold: float
    label: int  # terrain id of the best entry; -1: none yet (empty table or collecting)
    held_label: int  # causal: label of the last steady stride (what the robot believes now)
    margin: float
    estimate: float  # stiffness estimate [N/m], nan if unknown
    distance: float  # best score (Eq. 9 distance for the template matcher)
    new_entry: bool = False  # dynamic: this stride closed a run that became a new entry
    pending: int = -1  # dynamic: the terrain id a run being collected will get


@dataclass
class _Run:
    markers: list[np.ndarray] = field(default_factory=list)
    strides: list[int] = field(default_factory=list)
    gait: tuple = ()
    terrain_id: int = -1


class TerrainClassifier:
    def __init__(self, table: MarkerTable | None = None, mode: str = "static",
                 matcher: str = "template", k: int | None = None,
                 detector: SteadyDetector | None = None, novelty: float = DEFAULT_NOVELTY,
                 novelty_floor: float = DEFAULT_NOVELTY_FLOOR, min_run: int = MIN_RUN,
                 max_terrains: int | None = None):
        if mode not in ("static", "dynamic"):
            raise ValueError(f"mode must be 'static' or 'dynamic', got {mode!r}")
        if mode == "static" and (table is None or len(table) == 0):
            raise ValueError("static mode needs a marker table with at least one entry")
        self.mode = mode
        self.matcher_name = matcher
        make_matcher(matcher)  # validates the name
        self.k = table.k if table is not None else (k or DEFAULT_K)
        if k is not None and table is not None and k != table.k:
            raise ValueError(f"k={k} does not match the table's K={table.k}")
        self.table = table if table is not None else MarkerTable(self.k)
        self.initial_entries = len(self.table)
        self.detector = detector or SteadyDetector()
        self.novelty, self.novelty_floor, self.min_run = novelty, novelty_floor, min_run
        self.max_terrains = max_terrains
        self._matchers: dict[tuple, tuple] = {}
        self.reset()

    # -- state ------------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the walk so far (the table and what dynamic mode learned are kept)."""
        self.detector.reset()
        self._stride = 0
        self._held = -1
        self._gait: tuple | None = None
        self._carry: int | None = None
        self._run: _Run | None = None
        self.history: list[StrideLabel] = []

    def _matcher_for(self, key: tuple):
        """(entry indices, fitted matcher) for one gait; refitted when entries change."""
        idx = self.table.entries_for(key)
        cached = self._matchers.get(key)
        if cached is not None and cached[0] == idx:
            return cached
        if not idx:
            return idx, None
        m = make_matcher(self.matcher_name)
        entries = [self.table.entries[i] for i in idx]
        m.fit(np.array([e.marker for e in entries]), [e.samples for e in entries],
              [e.gait[0] for e in entries], self._period)
        self._matchers[key] = (idx, m)
        return idx, m

    def _novelty_threshold(self, markers: np.ndarray, run: _Run | None) -> float:
        """Eq. 9 distance beyond which a steady marker is a new ground."""
        if len(markers) >= 2:
            d = [np.linalg.norm(a - b, axis=1).sum() for i, a in enumerate(markers)
                 for b in markers[i + 1:]]
            return self.novelty * float(min(d))
        if run is not None and len(run.markers) >= 2:
            mean = np.mean(run.markers, axis=0)
            spread = np.mean([np.linalg.norm(m - mean, axis=1).sum() for m in run.markers])
            return self.novelty_floor * float(spread) + 1e-9
        return math.inf if len(markers) == 0 else 0.0

    # -- per stride ---------------------------------------------------------------------------
    def update(self, stride: Mapping[str, np.ndarray]) -> StrideLabel:
        self._period = sample_period(stride)
        key = gait_key(stride["gait"])
        gait_changed = self._gait is not None and key != self._gait
        if gait_changed:
            self._carry = self._held  # r changed, e did not
            if self._run is not None:
                self._close_run()
        self._gait = key
        st = self.detector.update(stride)
        marker = stride_marker(stride, self.k)
        label, margin, est, best = -1, 0.0, math.nan, math.inf
        new_entry = False

        idx, matcher = self._matcher_for(key)
        if matcher is not None:
            scores = matcher.scores(marker)
            j = int(np.argmin(scores))
            label = self.table.entries[idx[j]].terrain_id
            margin = matcher.margin(scores)
            best = float(scores[j])
            markers = np.array([self.table.entries[i].marker for i in idx])
            stiff = np.array([self.table.entries[i].stiffness for i in idx])
            est = interpolate_stiffness(marker, markers, stiff,
                                        np.linalg.norm(markers - marker[None], axis=2).sum(1))

        if self.mode == "dynamic":
            if st.steady and not gait_changed:
                markers = np.array([self.table.entries[i].marker for i in idx]) \
                    if idx else np.zeros((0, self.k, 4))
                eq9 = np.linalg.norm(markers - marker[None], axis=2).sum(1) if idx else []
                novel = (not idx) or (self._run is not None and self._run.gait == key) or \
                    float(np.min(eq9)) > self._novelty_threshold(markers, self._run)
                if novel:
                    if self._run is None:
                        self._run = _Run(gait=key, terrain_id=self._next_terrain_id())
                    if self._run.markers and self._run_is_other_ground(marker, key):
                        new_entry = self._close_run()
                        self._run = _Run(gait=key, terrain_id=self._next_terrain_id())
                    self._run.markers.append(marker)
                    self._run.strides.append(self._stride)
                    label, margin, est = self._run.terrain_id, 0.0, math.nan
            elif not st.steady and self._run is not None:
                new_entry = self._close_run()
        if st.steady and label >= 0:
            self._held = label
            self._carry = None if not gait_changed else self._carry
        if not st.steady and not gait_changed and st.disturbance:
            self._carry = None  # a ground-caused transient: the carried terrain is stale
        out = StrideLabel(st.steady, st.d, st.threshold, label, self._held, margin, est, best,
                          new_entry, self._run.terrain_id if self._run else -1)
        self.history.append(out)
        self._stride += 1
        return out

    def finish(self) -> bool:
        """End of the walk: turn a run still being collected into an entry."""
        return self._close_run() if self._run is not None else False

    # -- dynamic helpers --------------------------------------------------------------------------
    def _next_terrain_id(self) -> int:
        if self._carry is not None and self._carry >= 0:
            return self._carry
        ids = self.table.terrain_ids
        pending = [self._run.terrain_id] if self._run else []
        return max(ids + pending + [-1]) + 1

    def _run_is_other_ground(self, marker: np.ndarray, key: tuple) -> bool:
        """A steady marker far from the run's own mean: a boundary crossed without a transient."""
        run = self._run
        if len(run.markers) < 2:
            return False
        mean = np.mean(run.markers, axis=0)
        spread = max(np.linalg.norm(m - mean, axis=1).sum() for m in run.markers)
        return float(np.linalg.norm(marker - mean, axis=1).sum()) > \
            self.novelty_floor * spread + 1e-9 and spread > 0

    def _close_run(self) -> bool:
        run, self._run = self._run, None
        if run is None or len(run.markers) < self.min_run:
            return False
        if self.max_terrains is not None and run.terrain_id >= self.max_terrains:
            return False
        mean = np.mean(run.markers, axis=0)
        idx = self.table.entries_for(run.gait)
        if idx:  # merge into an existing entry if the run's mean matches it after all
            markers = np.array([self.table.entries[i].marker for i in idx])
            eq9 = np.linalg.norm(markers - mean[None], axis=2).sum(1)
            if float(eq9.min()) <= self._novelty_threshold(markers, None) and len(idx) >= 2:
                self._relabel(run.strides, self.table.entries[idx[int(eq9.argmin())]].terrain_id)
                return False
        self.table.add(TableEntry(mean, run.gait, run.terrain_id,
                                  f"dynamic-{run.terrain_id}", math.nan, np.array(run.markers)))
        return True

    def _relabel(self, strides: Sequence[int], terrain_id: int) -> None:
        for i in strides:
            if i < len(self.history):
                self.history[i].label = terrain_id


def gap_fill(labels: Sequence[int], steady: Sequence[bool]) -> np.ndarray:
    """Paper Section IV-B: strides in a transient take the dominant label of the steady period
    that follows; a transient at the end takes the last steady label."""
    labels = np.asarray(labels)
    steady = np.asarray(steady, bool)
    out = labels.copy()
    n = len(labels)
    i = 0
    while i < n:
        if steady[i]:
            i += 1
            continue
        j = i
        while j < n and not steady[j]:
            j += 1
        k = j
        while k < n and steady[k]:
            k += 1
        if k > j:
            vals, counts = np.unique(labels[j:k], return_counts=True)
            fill = vals[np.argmax(counts)]
        else:
            prev = labels[:i][steady[:i]]
            fill = prev[-1] if len(prev) else -1
        out[i:j] = fill
        i = j
    return out
