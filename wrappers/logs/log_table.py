"""A marker table built from labelled logs (paper Section IV-A, for any periodic robot).

One entry per ground: the mean of its steady strides' markers, and the markers themselves.
Channels of different units are compared in units of their spread: every channel is divided
by its standard deviation over all the table's markers (``scale``), then

- ``template``: Eq. 9, s_g = sum_k ||m(t_k) - m_g(t_k)||_2, label argmin;
- ``learned``: shrinkage LDA on the flattened markers (``matchers.LdaMatcher.fit_samples``);
- ``mlp``: a small feed-forward net on the flattened markers with calibrated probabilities
  (``mlp.Mlp``; its temperature fitted on held-out logs, ``groups``).

``learned`` and ``mlp`` score a marker by its negative log posterior (up to a constant), so
that a log's strides add up (``probabilistic``).

Saved as ``.npz`` with a JSON record of how its markers were made (K, channels, derivatives,
alignment channel), so that a log classified against it gets the same markers.
"""

from __future__ import annotations

import io
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.matchers import LdaMatcher, TemplateMatcher
from .io import LogError, _write_atomic
from .mlp import Mlp, best_temperature, held_groups

LOG_TABLE_FORMAT = 1
LOG_MATCHERS = ("template", "learned", "mlp")
DEFAULT_MATCHER = "learned"
LOG_SHRINKAGE = "ledoit-wolf"  # the LDA's shrinkage, as the training markers call for


def lda_log_posteriors(lda: LdaMatcher, x: np.ndarray) -> np.ndarray:
    """(N, grounds) calibrated log posteriors of flattened markers x (N, D): the LDA's linear
    scores divided by its temperature ``lda.temperature``."""
    raw = lda.offsets[None] - (x / lda.scale) @ lda.precision_means.T
    z = -raw / lda.temperature
    z = z - z.max(axis=1, keepdims=True)
    return z - np.log(np.exp(z).sum(axis=1, keepdims=True))


def calibrated_lda(x: np.ndarray, y: np.ndarray, n: int, groups: np.ndarray) -> LdaMatcher:
    """Shrinkage LDA (``LOG_SHRINKAGE``) on every marker, with the temperature that calibrates
    the posteriors of a fit without 20% of the logs on those logs (``mlp``'s split)."""
    lda = LdaMatcher(shrinkage=LOG_SHRINKAGE).fit_samples(x, y, n)
    lda.temperature = 1.0
    held = held_groups(groups, 0, y)
    if held.any() and (~held).any() and len(np.unique(y[~held])) == n:
        part = LdaMatcher(shrinkage=LOG_SHRINKAGE).fit_samples(x[~held], y[~held], n)
        part.temperature = 1.0
        lda.temperature = best_temperature(lda_log_posteriors(part, x[held]), y[held])
    return lda


@dataclass
class LogTable:
    labels: list[str]  # one entry per ground
    samples: list[np.ndarray]  # per ground (S_g, K, C'): the markers the entry averages
    names: tuple[str, ...]  # the logs' channel names, in order
    k: int
    derivatives: bool = False
    align_channel: int = 0
    matcher: str = DEFAULT_MATCHER
    groups: list[np.ndarray] | None = None  # per ground (S_g,): the log each marker came from
    period: float | None = None  # [s], the consensus period of the logs it was built from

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
        if self.matcher == "template":
            self._m = TemplateMatcher().fit(self.markers, [], [], 1.0)
            return
        x = np.concatenate([m / self.scale for m in self.samples])
        x = x.reshape(len(x), -1)
        y = np.concatenate([np.full(len(m), g) for g, m in enumerate(self.samples)])
        groups = np.concatenate(self.groups)
        if self.matcher == "learned":
            self._m = calibrated_lda(x, y, len(self.labels), groups)
        else:
            self._m = Mlp().fit(x, y, len(self.labels), groups)

    def fit_info(self) -> dict:
        """What the matcher was fitted to: markers per ground, and the learned matchers'
        shrinkage and temperature."""
        out = {"matcher": self.matcher, "markers": {g: len(m) for g, m in
                                                    zip(self.labels, self.samples, strict=True)}}
        if self.matcher == "learned":
            out["shrinkage"] = self._m.shrinkage_used
        if self.matcher != "template":
            out["temperature"] = self._m.temperature
        return out

    @property
    def probabilistic(self) -> bool:
        """Scores are negative log posteriors (up to a constant per marker): they add."""
        return self.matcher != "template"

    def __len__(self) -> int:
        return len(self.labels)

    def scores(self, marker: np.ndarray) -> np.ndarray:
        """Scores of one (K, C') marker against every ground, lower is better."""
        return self.scores_many(np.asarray(marker)[None])[0]

    def scores_many(self, markers: np.ndarray) -> np.ndarray:
        """(S, grounds) scores of S markers (S, K, C')."""
        z = np.asarray(markers) / self.scale
        if self.matcher == "mlp":
            return -self._m.log_proba(z.reshape(len(z), -1))
        if self.matcher == "learned":
            return -lda_log_posteriors(self._m, z.reshape(len(z), -1))
        return np.stack([self._m.scores(m) for m in z])

    def margin(self, scores: np.ndarray) -> float:
        if self.matcher in ("learned", "mlp"):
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
                "period": self.period}
        buf = io.BytesIO()
        np.savez(buf, meta=np.array(json.dumps(meta)),
                 **{f"samples_{g}": s for g, s in enumerate(self.samples)},
                 **{f"groups_{g}": s for g, s in enumerate(self.groups)})
        _write_atomic(Path(path), buf.getvalue())

    @classmethod
    def load(cls, path: str | Path) -> LogTable:
        try:
            z = np.load(path, allow_pickle=False)
            meta = json.loads(str(z["meta"]))
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as e:
            raise LogError(f"{path}: not a log table ({e})") from None
        if meta.get("kind") != "log_table" or meta.get("format") != LOG_TABLE_FORMAT:
            raise LogError(f"{path}: not a log table of format {LOG_TABLE_FORMAT} (kind "
                           f"{meta.get('kind')!r}, format {meta.get('format')!r})")
        n = len(meta["labels"])
        samples = [z[f"samples_{g}"] for g in range(n)]
        groups = [z[f"groups_{g}"] for g in range(n)] if f"groups_{n - 1}" in z else None
        return cls(meta["labels"], samples, tuple(meta["names"]), meta["k"],
                   meta["derivatives"], meta["align_channel"], meta["matcher"], groups,
                   meta.get("period"))
