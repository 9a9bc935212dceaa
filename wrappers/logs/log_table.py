"""A marker table built from labelled logs (paper Section IV-A, for any periodic robot).

One entry per ground: the mean of its strides' markers, and the markers themselves.
Channels of different units are compared in units of their spread: every channel is divided
by its standard deviation over all the table's markers (``scale``), then

- ``template``: Eq. 9, s_g = sum_k ||m(t_k) - m_g(t_k)||_2, label argmin (the paper's method
  alone: one mean marker per ground, every stride alike);
- ``learned``: shrinkage LDA on the flattened markers (``matchers.LdaMatcher.fit_samples``);
- ``logistic``: multinomial logistic regression on the flattened markers, and ``mlp``: a
  small net (``mlp.Mlp``, both trained in torch);
- ``auto`` (the default): whichever of ``learned`` and ``logistic`` labels more of the
  held-out 20% of the table's logs right (``AUTO_CANDIDATES``; ties: the smaller held-out
  cross-entropy), then refitted on every log; ``fit_info`` says which won. For the choice,
  ``logistic`` trains on at most ``AUTO_MAX_ROWS`` strides of each slot (a speed cap that
  kitt10's 4300 per slot do not reach); the winner is refitted on all of them.

Every learned matcher gives calibrated log posteriors: its temperature is fitted on the 20%
of the table's logs held out (whole logs, per ground), so that a log's strides add
(``probabilistic``).

Strides from a log's start (``positions``): logs that start at one phase of their clock
(markers phased from each log's start) begin off their limit cycle, and their first strides
are a start-up transient that is the same for every log on a ground. A table of such logs
keeps ``n_positions`` matchers: one for each of the first strides of a log (the stride's
index from the log's start), and one for the later strides, pooled. ``n_positions`` 0: one
matcher for every stride.

Saved as ``.npz`` with a JSON record of how its markers were made (K, channels, derivatives,
alignment channel, positions), so that a log classified against it gets the same markers;
the matchers are refitted from the markers when a table is loaded.
"""

from __future__ import annotations

import io
import json
import warnings
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.matchers import LdaMatcher, TemplateMatcher
from .io import LogError, _write_atomic
from .mlp import TORCH_HINT, Mlp, _log_softmax, best_temperature, held_groups, torch_available

LOG_TABLE_FORMAT = 2
LOG_MATCHERS = ("auto", "learned", "logistic", "mlp", "template")
DEFAULT_MATCHER = "auto"
AUTO_CANDIDATES = ("learned", "logistic")  # what ``auto`` chooses among
NUMPY_MATCHERS = ("learned",)  # the candidates that train without torch
AUTO_MAX_ROWS = 8000  # strides a torch candidate trains on for ``auto``'s choice (speed)
LOG_SHRINKAGE = "ledoit-wolf"  # the LDA's shrinkage, as the training markers call for


def lda_log_posteriors(lda: LdaMatcher, x: np.ndarray) -> np.ndarray:
    """(N, grounds) calibrated log posteriors of flattened markers x (N, D): the LDA's linear
    scores divided by its temperature ``lda.temperature``."""
    raw = lda.offsets[None] - (x / lda.scale) @ lda.precision_means.T
    return _log_softmax(-raw / lda.temperature)


class CalibratedLda:
    """Shrinkage LDA (``LOG_SHRINKAGE``) with the ``Mlp``'s interface: ``fit_held`` (fit
    without the held rows, temperature on them), ``refit`` (on every row, the temperature
    kept), ``log_proba``."""

    def __init__(self, shrinkage=None):
        self.shrinkage = LOG_SHRINKAGE if shrinkage is None else shrinkage
        self.temperature = 1.0

    def _fit(self, x, y, n):
        lda = LdaMatcher(shrinkage=self.shrinkage).fit_samples(x, y, n)
        lda.temperature = 1.0
        return lda

    def fit_held(self, x, y, n, held):
        self.n = n
        part = self._fit(x[~held], y[~held], n)
        self.temperature = best_temperature(-(part.offsets[None] - (x[held] / part.scale)
                                              @ part.precision_means.T), y[held])
        part.temperature = self.temperature
        self.lda = part
        return lda_log_posteriors(part, x[held])

    def refit(self, x, y):
        self.lda = self._fit(x, y, self.n)
        self.lda.temperature = self.temperature
        return self

    def fit(self, x, y, n, groups=None):
        """On every row, uncalibrated (T = 1): too few logs to hold some out."""
        self.n = n
        return self.refit(x, y)

    @property
    def shrinkage_used(self) -> float:
        return self.lda.shrinkage_used

    def log_proba(self, x):
        return lda_log_posteriors(self.lda, x)


def calibrated_lda(x: np.ndarray, y: np.ndarray, n: int, groups: np.ndarray) -> LdaMatcher:
    """Shrinkage LDA (``LOG_SHRINKAGE``) on every marker, with the temperature that calibrates
    the posteriors of a fit without 20% of the logs on those logs (``mlp``'s split)."""
    m = CalibratedLda()
    held = held_groups(groups, 0, y)
    if held.any() and (~held).any() and len(np.unique(y[~held])) == n:
        m.fit_held(x, y, n, held)
        m.refit(x, y)
    else:
        m.fit(x, y, n, groups)
    return m.lda


def _new(kind: str, seed: int = 0):
    """An unfitted calibrated matcher of ``kind`` ("learned", "logistic" or "mlp")."""
    if kind == "learned":
        return CalibratedLda()
    return Mlp(hidden=0, seed=seed) if kind == "logistic" else Mlp(seed=seed)


def _slot(positions: np.ndarray, n_positions: int) -> np.ndarray:
    """The matcher of each stride: its index from the log's start, the later ones pooled in
    slot ``n_positions`` (every stride in slot 0 when ``n_positions`` is 0)."""
    return np.minimum(np.asarray(positions), n_positions)


@dataclass
class LogTable:
    labels: list[str]  # one entry per ground
    samples: list[np.ndarray]  # per ground (S_g, K, C'): the markers the entry averages
    names: tuple[str, ...]  # the logs' channel names, in order
    k: int
    derivatives: bool = False
    align_channel: int | None = 0
    matcher: str = DEFAULT_MATCHER
    groups: list[np.ndarray] | None = None  # per ground (S_g,): the log each marker came from
    period: float | None = None  # [s], the consensus period of the logs it was built from
    positions: list[np.ndarray] | None = None  # per ground (S_g,): stride index from start
    n_positions: int = 0  # strides from a log's start with a matcher of their own
    seed: int = 0  # of the learned matchers' start and calibration split
    one_clock: bool = False  # its logs ran one clock of ``period``: a log classified alone
    # against it takes that period (the markers of a positional table are phased by it)

    def __post_init__(self) -> None:
        if self.matcher not in LOG_MATCHERS:
            raise LogError(f"matcher must be one of {LOG_MATCHERS}, got {self.matcher!r}")
        if len(self.labels) < 1 or len(self.labels) != len(self.samples):
            raise LogError(f"a log table needs at least one ground with markers, got "
                           f"{len(self.labels)} labels and {len(self.samples)} marker sets")
        self.samples = [np.asarray(s, dtype=np.float64) for s in self.samples]
        every = np.concatenate(self.samples)
        s = every.reshape(-1, every.shape[-1]).std(axis=0)
        self.scale = np.where(s > 0, s, 1.0)
        self.markers = np.stack([m.mean(axis=0) for m in self.samples]) / self.scale
        if self.groups is None:  # each marker its own log
            counts = np.cumsum([0] + [len(m) for m in self.samples])
            self.groups = [np.arange(a, b) for a, b in zip(counts[:-1], counts[1:],
                                                            strict=True)]
        self.groups = [np.asarray(g, dtype=np.int64) for g in self.groups]
        if [len(g) for g in self.groups] != [len(m) for m in self.samples]:
            raise LogError("a log table's groups must give one log per marker of each ground")
        if self.positions is None:
            self.positions = [np.zeros(len(m), np.int64) for m in self.samples]
        self.positions = [np.asarray(p, dtype=np.int64) for p in self.positions]
        if [len(p) for p in self.positions] != [len(m) for m in self.samples]:
            raise LogError("a log table's positions must give one index per marker")
        self.chosen = self.matcher
        self.validation: dict[str, float] = {}
        if self.matcher == "template":
            self.n_positions = 0
            self._m = TemplateMatcher().fit(self.markers, [], [], 1.0)
            return
        x = np.concatenate([m / self.scale for m in self.samples])
        x = x.reshape(len(x), -1)
        y = np.concatenate([np.full(len(m), g) for g, m in enumerate(self.samples)])
        groups = np.concatenate(self.groups)
        slot = _slot(np.concatenate(self.positions), self.n_positions)
        self._subs = self._fit_subs(x, y, groups, slot)

    def _fit_subs(self, x, y, groups, slot) -> dict:
        """One calibrated matcher per slot (``_slot``); for ``auto``, the candidate that labels
        more held-out logs right (their strides' log posteriors summed)."""
        n = len(self.labels)
        held = held_groups(groups, self.seed, y)
        slots = [int(v) for v in np.unique(slot)]
        can_hold = held.any() and (~held).any() and all(
            len(np.unique(y[(slot == v) & ~held])) == n and (held & (slot == v)).any()
            for v in slots)
        kinds = AUTO_CANDIDATES if self.matcher == "auto" else (self.matcher,)
        if self.matcher == "auto" and not torch_available():
            warnings.warn(f"matcher 'auto' without torch chooses among {NUMPY_MATCHERS} only "
                          f"({TORCH_HINT})", UserWarning, stacklevel=3)
            kinds = tuple(k for k in kinds if k in NUMPY_MATCHERS)
        if not can_hold:  # too few logs to hold some out: uncalibrated, the first candidate
            kind = kinds[0]
            self.chosen = kind
            return {v: _new(kind, self.seed).fit(x[slot == v], y[slot == v], n, groups[slot == v])
                    for v in slots}
        fitted, score = {}, {}
        hg, hy = groups[held], y[held]
        logs, first = np.unique(hg, return_index=True)
        for kind in kinds:
            lp = np.zeros((int(held.sum()), n))
            subs = {}
            for v in slots:
                rows = slot == v
                m = _new(kind, self.seed)
                cap = {} if kind == "learned" or self.matcher != "auto" else \
                    {"max_rows": AUTO_MAX_ROWS}
                lp[rows[held]] = m.fit_held(x[rows], y[rows], n, held[rows], **cap)
                subs[v] = m
            per_log = np.zeros((len(logs), n))
            np.add.at(per_log, np.searchsorted(logs, hg), lp)
            right = float(np.mean(per_log.argmax(axis=1) == hy[first]))
            nll = float(-np.mean(lp[np.arange(len(hy)), hy]))
            fitted[kind], score[kind] = subs, (right, -nll)
        best = max(kinds, key=lambda kd: score[kd])
        self.chosen = best
        self.validation = {kd: score[kd][0] for kd in kinds}
        for v, m in fitted[best].items():
            rows = slot == v
            m.refit(x[rows], y[rows])
        return fitted[best]

    def fit_info(self) -> dict:
        """What the matcher was fitted to: markers per ground, the matcher ``auto`` chose and
        the held-out share of logs each candidate labelled right, the positions, and the
        learned matchers' shrinkage and temperature (one per slot)."""
        out = {"matcher": self.matcher, "chosen": self.chosen,
               "markers": {g: len(m) for g, m in zip(self.labels, self.samples, strict=True)},
               "n_positions": self.n_positions}
        if self.validation:
            out["validation_logs_right"] = self.validation
        if self.matcher != "template":
            subs = [self._subs[v] for v in sorted(self._subs)]
            one = (lambda v: v[0]) if len(subs) == 1 else list  # a number, or one per slot
            if self.chosen == "learned":
                out["shrinkage"] = one([m.shrinkage_used for m in subs])
            out["temperature"] = one([m.temperature for m in subs])
        return out

    @property
    def probabilistic(self) -> bool:
        """Scores are negative log posteriors (up to a constant per marker): they add."""
        return self.matcher != "template"

    def __len__(self) -> int:
        return len(self.labels)

    def scores(self, marker: np.ndarray, position: int = 0) -> np.ndarray:
        """Scores of one (K, C') marker against every ground, lower is better."""
        return self.scores_many(np.asarray(marker)[None], np.array([position]))[0]

    def scores_many(self, markers: np.ndarray, positions: np.ndarray | None = None
                    ) -> np.ndarray:
        """(S, grounds) scores of S markers (S, K, C'); ``positions`` (S,): each stride's
        index from its log's start (None: 0, 1, ... S - 1, one log's strides in order)."""
        z = np.asarray(markers) / self.scale
        if self.matcher == "template":
            return np.stack([self._m.scores(m) for m in z])
        pos = np.arange(len(z)) if positions is None else np.asarray(positions)
        slot = _slot(pos, self.n_positions)
        flat = z.reshape(len(z), -1)
        out = np.zeros((len(z), len(self.labels)))
        for v in np.unique(slot):
            rows = slot == v
            m = self._subs.get(int(v)) or self._subs[max(self._subs)]
            out[rows] = -m.log_proba(flat[rows])
        return out

    def margin(self, scores: np.ndarray) -> float:
        if self.matcher != "template":
            return LdaMatcher.margin(scores)
        return self._m.margin(scores)

    def check_log(self, names: tuple[str, ...], source: str) -> None:
        if tuple(names) != tuple(self.names):
            missing = [n for n in self.names if n not in names]
            extra = [n for n in names if n not in self.names]
            what = (f"it lacks the table's channels {missing}" if missing else
                    "its channels are in another order" if not extra else "")
            what += ("; " if what and extra else "") + (f"the table has no {extra}" if extra
                                                       else "")
            raise LogError(f"{source}: {what}: the log's channels {list(names)}, the "
                           f"table's {list(self.names)} (same names, same order; pick them "
                           "with channels= / --channels)")

    # -- files ------------------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        meta = {"format": LOG_TABLE_FORMAT, "kind": "log_table", "labels": self.labels,
                "names": list(self.names), "k": self.k, "derivatives": self.derivatives,
                "align_channel": self.align_channel, "matcher": self.matcher,
                "period": self.period, "n_positions": self.n_positions, "seed": self.seed,
                "one_clock": self.one_clock}
        buf = io.BytesIO()
        np.savez(buf, meta=np.array(json.dumps(meta)),
                 **{f"samples_{g}": s for g, s in enumerate(self.samples)},
                 **{f"groups_{g}": s for g, s in enumerate(self.groups)},
                 **{f"positions_{g}": s for g, s in enumerate(self.positions)})
        _write_atomic(Path(path), buf.getvalue())

    @classmethod
    def load(cls, path: str | Path) -> LogTable:
        try:
            z = np.load(path, allow_pickle=False)
            meta = json.loads(str(z["meta"]))
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as e:
            raise LogError(f"{path}: not a log table ({e})") from None
        if meta.get("kind") != "log_table" or meta.get("format") not in (1, LOG_TABLE_FORMAT):
            raise LogError(f"{path}: not a log table of format {LOG_TABLE_FORMAT} (kind "
                           f"{meta.get('kind')!r}, format {meta.get('format')!r})")
        n = len(meta["labels"])
        samples = [z[f"samples_{g}"] for g in range(n)]
        groups = [z[f"groups_{g}"] for g in range(n)] if f"groups_{n - 1}" in z else None
        positions = [z[f"positions_{g}"] for g in range(n)] if f"positions_{n - 1}" in z \
            else None
        return cls(meta["labels"], samples, tuple(meta["names"]), meta["k"],
                   meta["derivatives"], meta["align_channel"], meta["matcher"], groups,
                   meta.get("period"), positions, meta.get("n_positions", 0),
                   meta.get("seed", 0), meta.get("one_clock", False))
