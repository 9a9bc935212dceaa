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

With a detector of ``max_period`` > 1, a stride steady on a period-n cycle is matched by the
mean marker of the cycle's last n strides (one stride's marker alternates along the cycle; the
mean over a period does not).

Static mode also says when a steady marker lies outside the table (issue 16, ``coverage``):
``StrideLabel.unknown`` when its table distance (to the segment between its two best entries)
exceeds ``coverage.unknown_limit``: the noise-free allowance (``novelty_rel`` x the size of
the nearest table point plus ``novelty_z`` x the entries' spread) combined per bin in
quadrature with the mean sensor-noise norm, plus ``novelty_z`` standard deviations of the
noisy Eq. 9 sum; and
``StrideLabel.extrapolated`` when the stiffness estimate's projection lies beyond its two
entries by more than ``novelty_z`` x (noise distance + spread). ``extrapolated`` is always
computed; the unknown test (about 50% more per stride, ``make bench``) only with
``unknown=True`` (static mode),
which then gives an unknown stride the label ``UNKNOWN``.
Dynamic mode keeps its own logic: a stride farther than the novelty threshold from every
*entry* starts a new ground (a ground between two entries is new to it, but covered for
static mode, whose table is interpolated).

With ``complete_gait`` (static mode), a steady stride of a clock the table lacks, played
for two strides running (so that Eq. 3 compared two samples of that clock's return map),
asks it for that clock's entries (``clock_entries.ClockEntries``: the env simulates the clock
on the table's grounds, once per clock); they join the table and the stride is matched at
once. A clock that changes every stride (a stochastic policy) never asks.

Nothing here reads the true terrain. ``gap_fill`` is the paper's offline filling of transients.
"""

from __future__ import annotations

import math
import warnings
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .coverage import bin_noise, entry_spread, nearest_point, unknown_limit
from .features import StrideFeatures
from .markers import DEFAULT_K, resample_bins, sample_period, stride_errors
from .matchers import make_matcher, stiffness_estimate
from .poincare import SteadyDetector
from .table import MarkerTable, TableEntry, gait_key

# Novelty (dynamic mode): a steady marker is a new ground when its Eq. 9 distance to every entry
# of its gait exceeds NOVELTY_REL x its own size (sum_k ||m(t_k)||; markers move by up to 2.5%
# of that when dt is halved, tests/test_physics.py) plus NOVELTY_Z x the distance that sensor
# noise alone puts between two markers of one ground (from the detector's noise estimate).
DEFAULT_NOVELTY_REL = 0.05
DEFAULT_NOVELTY_Z = 3.0
MIN_RUN = 4  # steady strides needed before a new entry is made
UNKNOWN = -2  # static mode with unknown=True: the label of a steady stride outside the table


@dataclass
class StrideLabel:
    """The classifier's answer for one stride."""

    steady: bool
    d: float  # Eq. 3
    threshold: float
    stride_label: int  # this stride's label: the terrain id of its best entry; -1: none
    # (empty table, a stride on no clock's cycle, or a dynamic run being collected)
    held_label: int  # the label held: that of the last steady stride (what the robot believes
    # now, and what the wrapper's one-hot shows)
    margin: float
    estimate: float  # stiffness estimate [N/m], nan if unknown
    distance: float  # best score (Eq. 9 distance for the template matcher)
    new_entry: bool = False  # dynamic: this stride closed a run that became a new entry
    pending: int = -1  # dynamic: the terrain id a run being collected will get
    unknown: bool = False  # steady and farther than ``unknown_limit`` from the table
    extrapolated: bool = False  # the stiffness estimate is clipped at the end of its entries
    table_distance: float = math.nan  # Eq. 9 distance to the table's chain (``coverage``)
    unknown_limit: float = math.nan  # the table distance beyond which a steady stride is unknown

    @property
    def label(self) -> int:
        """``stride_label`` (its name before 0.8, kept as an alias)."""
        return self.stride_label


@dataclass
class _Run:
    markers: list[np.ndarray] = field(default_factory=list)
    strides: list[int] = field(default_factory=list)
    gait: tuple = ()
    terrain_id: int = -1
    held_before: int = -1  # the held label when the run began (restored if it is dropped)


class TerrainClassifier:
    """The dynamic-coupling classifier: ``update(stride)`` -> ``StrideLabel``, one stride at a
    time (``stride``: a mapping with the channels of ``info["stride"]``); ``reset()`` at a new
    walk; ``history`` the labels so far. See the module docstring for the method.

    Args:
        table: the marker table (static mode: required, at least one entry; dynamic mode:
            where to start, None for empty).
        mode: ``"static"`` (paper Section IV) or ``"dynamic"`` (Section V, learns new grounds).
        matcher: ``"template"`` (Eq. 9) or ``"learned"`` (LDA on the same markers).
        k: marker samples per stride (default: the table's; must match it).
        detector: the steady-state test (default ``poincare.SteadyDetector()``).
        novelty_rel, novelty_z: dynamic mode's novelty threshold (relative to the entry's
            size; standard deviations of the entries' spread), also the unknown test's.
        min_run: dynamic mode, steady strides a run needs to become an entry.
        max_terrains: dynamic mode, at most this many grounds (None: no limit).
        unknown: static mode, flag steady strides outside the table (``StrideLabel.unknown``,
            label ``UNKNOWN``).
        complete_gait: static mode, ``clock -> [TableEntry]`` for a clock the table lacks
            (``clock_entries.ClockEntries``).
    """

    def __init__(self, table: MarkerTable | None = None, mode: str = "static",
                 matcher: str = "template", k: int | None = None,
                 detector: SteadyDetector | None = None,
                 novelty_rel: float = DEFAULT_NOVELTY_REL, novelty_z: float = DEFAULT_NOVELTY_Z,
                 min_run: int = MIN_RUN, max_terrains: int | None = None,
                 unknown: bool = False, complete_gait=None):
        if mode not in ("static", "dynamic"):
            raise ValueError(f"mode must be 'static' or 'dynamic', got {mode!r}")
        if unknown and mode == "dynamic":
            raise ValueError("TerrainClassifier: unknown=True is for static mode; dynamic mode "
                             "makes a new entry of a ground outside its table")
        self.unknown = bool(unknown)
        if complete_gait is not None and mode == "dynamic":
            raise ValueError("TerrainClassifier: complete_gait is for static mode; dynamic mode "
                             "learns the entries of a new clock while walking")
        self.complete_gait = complete_gait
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
        self.novelty_rel, self.novelty_z, self.min_run = novelty_rel, novelty_z, min_run
        self.max_terrains = max_terrains
        self._matchers: dict[tuple, tuple] = {}
        self._warned: set[tuple] = set()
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
        self._noise_distance = 0.0
        self._recent: deque[np.ndarray | None] = deque(maxlen=self.detector.max_period)
        self.history: list[StrideLabel] = []

    def _matcher_for(self, key: tuple):
        """(entry indices, fitted matcher, markers, stiffnesses, spreads, the stiffness
        estimate's cache) for one gait; refitted when the table's entries change."""
        cached = self._matchers.get(key)
        if cached is not None and cached[5] == len(self.table):
            return cached[:5] + (cached[6],)
        idx = self.table.entries_for(key)
        if not idx:
            return idx, None, None, None, None, None
        m = make_matcher(self.matcher_name)
        entries = [self.table.entries[i] for i in idx]
        markers = np.array([e.marker for e in entries])
        m.fit(markers, [e.samples for e in entries], [e.gait[0] for e in entries], self._period)
        stiffness = np.array([e.stiffness for e in entries])
        spreads = np.array([entry_spread(e.marker, e.samples) for e in entries])
        pairs: dict = {}  # stiffness_estimate's per-entry-pair work
        self._matchers[key] = (idx, m, markers, stiffness, spreads, len(self.table), pairs)
        return idx, m, markers, stiffness, spreads, pairs

    def _novelty_threshold(self, marker: np.ndarray) -> float:
        """Eq. 9 distance beyond which a steady marker is not the ground of an entry."""
        size = float(np.linalg.norm(marker, axis=1).sum())
        return self.novelty_rel * size + self.novelty_z * self._noise_distance

    def _eq9(self, marker: np.ndarray, idx: list[int]) -> np.ndarray:
        if not idx:
            return np.zeros(0)
        markers = np.array([self.table.entries[i].marker for i in idx])
        return np.linalg.norm(markers - marker[None], axis=2).sum(1)

    # -- per stride ---------------------------------------------------------------------------
    def entry_markers(self, key: tuple) -> np.ndarray | None:
        """The markers the template matcher of gait ``key`` scores against, once fitted and
        current (else None): what ``features.batch_features`` takes as ``entries``."""
        cached = self._matchers.get(key)
        if cached is None or cached[5] != len(self.table) or cached[1].name != "template":
            return None
        return cached[2]

    def update(self, stride: Mapping[str, np.ndarray],
               features: StrideFeatures | None = None) -> StrideLabel:
        """Label one stride. ``features``: its ``StrideFeatures`` when already computed
        (``features.batch_features``, for many strides at once); the answer is the same."""
        if features is not None and (features.marker.shape[0] != self.k or
                                     features.window != self.detector.window):
            raise ValueError(f"TerrainClassifier.update: features of K={features.marker.shape[0]}"
                             f" and window {features.window}, the classifier has K={self.k} "
                             f"and window {self.detector.window}")
        self._period = sample_period(stride)
        key = features.key if features is not None and features.key is not None else \
            gait_key(stride["gait"])
        gait_changed = self._gait is not None and key != self._gait
        if gait_changed:
            if self._run is not None:
                self._close_run()
            self._carry = self._held  # r changed, e did not (after the run closed or merged)
            self._recent.clear()
        self._gait = key
        if features is None:
            errors = stride_errors(stride)
            st = self.detector.update(stride, errors, self._period)
        else:
            st = self.detector.update(stride, None, self._period, features.sample,
                                      features.sigma)
        label, margin, est, best = -1, 0.0, math.nan, math.inf
        new_entry = unknown = extrapolated = False
        dist = limit_u = math.nan
        self._noise_distance = noise_eq9(st.sigma, len(stride["t"]), self.k, self._period)

        idx, matcher, markers, stiff, spreads, pairs = self._matcher_for(key)
        if matcher is None and st.steady and not gait_changed and \
                self.complete_gait is not None:
            for entry in self.complete_gait(key):  # a clock the table lacks, simulated once
                self.table.add(entry)
            idx, matcher, markers, stiff, spreads, pairs = self._matcher_for(key)
        # the stride's marker (Eq. 8), which only a match, a dynamic run or a later stride's
        # mean over a cycle reads: a static stride of a clock the table lacks skips it
        if matcher is not None or self.mode == "dynamic" or self.detector.max_period > 1:
            marker = resample_bins(errors, self.k) if features is None else features.marker
        else:
            marker = None
        self._recent.append(marker)
        if st.period > 1 and len(self._recent) >= st.period:  # the mean over one cycle
            marker = np.mean(list(self._recent)[-st.period:], axis=0)
        if matcher is None and self.mode == "static" and self.complete_gait is None and \
                not self._warned:
            self._warned.add(key)
            warnings.warn(f"TerrainClassifier: the table has no entry for gait {key}; strides "
                          "of such gaits get no label (build a table for them with "
                          "`rhex-gym build-table`); warned once",
                          RuntimeWarning, stacklevel=2)
        if matcher is not None:
            if features is not None and features.scores is not None and \
                    features.entries is markers and marker is features.marker:
                # Eq. 9, its order and margin, computed with the other strides
                scores, order, margin = features.scores, features.order, features.margin
            else:
                scores = matcher.scores(marker)
                order = np.argsort(scores, kind="stable")  # order[0] is argmin's first best
                margin = matcher.margin(scores, order)
            j = int(order[0])
            label = self.table.entries[idx[j]].terrain_id
            best = float(scores[j])
            if matcher.name != "template":
                eq9 = np.linalg.norm(markers - marker[None], axis=2).sum(1)
                order = np.argsort(eq9, kind="stable")
            else:
                eq9 = scores
            est, over = stiffness_estimate(marker, markers, stiff, eq9, pairs, order)
            if self.unknown:  # the coverage test costs about 50% more per stride: opt-in
                point, e1, e2 = nearest_point(marker, markers, eq9)
                dist = float(np.linalg.norm(marker - point, axis=1).sum())
                spread = max(spreads[e1], spreads[e2])
                averaged = st.period if st.period > 1 and len(self._recent) >= st.period else 1
                limit_u = unknown_limit(point, spread, bin_noise(self._noise_distance, self.k,
                                                                 averaged),
                                        self.novelty_rel, self.novelty_z)
                unknown = bool(st.steady and dist > limit_u)
                if unknown:
                    label = UNKNOWN
            else:
                spread = max(spreads[int(order[0])], spreads[int(order[min(1, len(order) - 1)])])
            extrapolated = bool(over > self.novelty_z * (self._noise_distance + spread))

        if self.mode == "dynamic":
            if st.steady and not gait_changed:
                limit = self._novelty_threshold(marker)
                run = self._run
                if run is not None:
                    mean = np.mean(run.markers, axis=0)
                    if float(np.linalg.norm(marker - mean, axis=1).sum()) > limit:
                        new_entry = self._close_run()  # a boundary crossed without a transient
                        run = None
                if run is None:
                    eq9 = self._eq9(marker, idx)
                    if len(eq9) == 0 or float(eq9.min()) > limit:
                        self._run = run = _Run(gait=key, terrain_id=self._next_terrain_id(),
                                               held_before=self._held)
                if run is not None:
                    run.markers.append(marker)
                    run.strides.append(self._stride)
                    label, margin, est = run.terrain_id, 0.0, math.nan
            elif not st.steady and self._run is not None:
                new_entry = self._close_run()
        if st.steady and label != -1:
            self._held = label
            self._carry = None if not gait_changed else self._carry
        if not st.steady and not gait_changed and st.disturbance:
            self._carry = None  # a ground-caused transient: the carried terrain is stale
        out = StrideLabel(st.steady, st.d, st.threshold, label, self._held, margin, est, best,
                          new_entry, self._run.terrain_id if self._run else -1, unknown,
                          extrapolated, dist, limit_u)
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

    def _close_run(self) -> bool:
        """Turn the collected run into an entry; or merge it into a matching entry; or drop it
        (too short, or the table is full). A dropped run's strides lose their provisional
        label, which is then free again, so that no label ever names two grounds."""
        run, self._run = self._run, None
        if run is None:
            return False
        too_short = len(run.markers) < self.min_run
        full = self.max_terrains is not None and run.terrain_id >= self.max_terrains
        if too_short or full:
            self._replace_label(run, -1, run.held_before)
            return False
        mean = np.mean(run.markers, axis=0)
        idx = self.table.entries_for(run.gait)
        eq9 = self._eq9(mean, idx)
        if len(eq9) and float(eq9.min()) <= self._novelty_threshold(mean):
            # the run's mean matches an entry after all (its first strides were off): merge
            merged = self.table.entries[idx[int(eq9.argmin())]].terrain_id
            self._replace_label(run, merged, merged)
            return False
        self.table.add(TableEntry(mean, run.gait, run.terrain_id,
                                  f"dynamic-{run.terrain_id}", math.nan, np.array(run.markers)))
        return True

    def _replace_label(self, run: _Run, label: int, held: int) -> None:
        for i in run.strides:
            if i < len(self.history):
                self.history[i].stride_label = label
                if self.history[i].held_label == run.terrain_id:
                    self.history[i].held_label = held
        if self._held == run.terrain_id:
            self._held = held


def noise_eq9(sigma: float, n: int, k: int, period: float) -> float:
    """Expected Eq. 9 distance between two markers of the same limit cycle that sensor noise
    sigma [rad] alone causes: K bins, each a 4-vector of bin-mean angle noise (variance
    sigma^2 / w per leg, w = n / K samples) and bin speed noise (2 sigma^2 / (w T)^2), doubled
    for the difference of two markers."""
    if sigma <= 0:
        return 0.0
    w = n / k
    var = 2.0 * (2.0 * sigma ** 2 / w + 2.0 * 2.0 * sigma ** 2 / (w * period) ** 2)
    return k * math.sqrt(var)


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
