"""A marker table built from labelled logs (paper Section IV-A, for any periodic robot).

One entry per ground: the mean of its steady strides' markers, and the markers themselves.
Channels of different units are compared in units of their spread: every channel is divided
by its standard deviation over all the table's markers (``scale``), then

- ``template``: Eq. 9, s_g = sum_k ||m(t_k) - m_g(t_k)||_2, label argmin;
- ``learned``: shrinkage LDA on the flattened markers (``matchers.LdaMatcher.fit_samples``).

Saved as ``.npz`` with a JSON record of how its markers were made (K, channels, derivatives,
alignment channel), so that a log classified against it gets the same markers.
"""

from __future__ import annotations

import io
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..matchers import LdaMatcher, TemplateMatcher
from .io import LogError

LOG_TABLE_FORMAT = 1
LOG_MATCHERS = ("template", "learned")


@dataclass
class LogTable:
    labels: list[str]  # one entry per ground
    samples: list[np.ndarray]  # per ground (S_g, K, C'): the markers the entry averages
    names: tuple[str, ...]  # the logs' channel names, in order
    k: int
    derivatives: bool = False
    align_channel: int = 0
    matcher: str = "template"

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
        if self.matcher == "template":
            self._m = TemplateMatcher().fit(self.markers, [], [], 1.0)
        else:
            x = np.concatenate([m / self.scale for m in self.samples])
            y = np.concatenate([np.full(len(m), g) for g, m in enumerate(self.samples)])
            self._m = LdaMatcher().fit_samples(x.reshape(len(x), -1), y, len(self.labels))

    def __len__(self) -> int:
        return len(self.labels)

    def scores(self, marker: np.ndarray) -> np.ndarray:
        """Scores of one (K, C') marker against every ground, lower is better."""
        return self._m.scores(np.asarray(marker) / self.scale)

    def margin(self, scores: np.ndarray) -> float:
        return self._m.margin(scores)

    def check_log(self, names: tuple[str, ...], source: str) -> None:
        if tuple(names) != tuple(self.names):
            raise LogError(f"{source}: channels {list(names)} do not match the table's "
                           f"{list(self.names)} (same names, same order)")

    # -- files ------------------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        meta = {"format": LOG_TABLE_FORMAT, "kind": "log_table", "labels": self.labels,
                "names": list(self.names), "k": self.k, "derivatives": self.derivatives,
                "align_channel": self.align_channel, "matcher": self.matcher}
        buf = io.BytesIO()
        np.savez(buf, meta=np.array(json.dumps(meta)),
                 **{f"samples_{g}": s for g, s in enumerate(self.samples)})
        p = Path(path)
        tmp = p.with_name(f".{p.name}.partial")
        tmp.write_bytes(buf.getvalue())
        os.replace(tmp, p)

    @classmethod
    def load(cls, path: str | Path) -> LogTable:
        try:
            z = np.load(path, allow_pickle=False)
            meta = json.loads(str(z["meta"]))
        except (OSError, ValueError, KeyError) as e:
            raise LogError(f"{path}: not a log table ({e})") from None
        if meta.get("kind") != "log_table" or meta.get("format") != LOG_TABLE_FORMAT:
            raise LogError(f"{path}: not a log table of format {LOG_TABLE_FORMAT} (kind "
                           f"{meta.get('kind')!r}, format {meta.get('format')!r})")
        samples = [z[f"samples_{g}"] for g in range(len(meta["labels"]))]
        return cls(meta["labels"], samples, tuple(meta["names"]), meta["k"],
                   meta["derivatives"], meta["align_channel"], meta["matcher"])
