"""Plain learned baselines on raw windows, for judging the stride markers on one's own data:
logistic regression and a small net (``mlp.Mlp``, both trained in torch, calibrated the same
way) on one fixed window of raw samples per log, the way a learned terrain classifier is
commonly built from short runs. Raw windows work only where every log starts its clock at
its start (a time is then a phase); they are a baseline, never the default.

Each log's window is its first ``window`` seconds, resampled by linear interpolation onto
``round(window * rate)`` instants (``rate``: the median sample rate of the logs), every
channel as logged (its error against the reference where the log has ``.ref`` columns, as
the markers use it); no clock, no strides. A log shorter than the window is
left out with that reason. ``cross_validate_windows`` uses the folds it is given, so that the
baseline and the markers are judged on the same logs.
"""

from __future__ import annotations

import numpy as np

from .classify import ground_of
from .io import JointLog
from .mlp import Mlp

DEFAULT_WINDOW = 4.0  # [s]


def raw_window(log: JointLog, window: float, samples: int) -> np.ndarray | None:
    """(samples * C,) the log's first ``window`` [s] on a uniform grid; None if shorter."""
    if log.t[-1] - log.t[0] < window * (1 - 1e-9) - 1.0 / log.rate:
        return None
    grid = log.t[0] + window * np.arange(samples) / samples
    x = log.errors()
    return np.stack([np.interp(grid, log.t, x[:, c]) for c in range(x.shape[1])],
                    axis=1).ravel()


BASELINES = {"logistic": 0, "mlp": None}  # name: hidden units (None: ``mlp.HIDDEN``)


def cross_validate_windows(logs: list[JointLog], folds: list[list[int]],
                           window: float = DEFAULT_WINDOW, seed: int = 0) -> dict:
    """Per-log accuracy of each raw-window model (``BASELINES``) over ``folds`` (test
    indices into ``logs``); ``per_log_accuracy``: the better of the two."""
    rate = float(np.median([log.rate for log in logs]))
    samples = max(2, round(window * rate))
    feats = [raw_window(log, window, samples) for log in logs]
    short = [logs[i].source for i, f in enumerate(feats) if f is None]
    grounds = sorted({ground_of(log) for log in logs})
    y = np.array([grounds.index(ground_of(log)) for log in logs])
    models = {}
    for name, hidden in BASELINES.items():
        right = n = 0
        for test in folds:
            held = set(test)
            train = [i for i in range(len(logs)) if i not in held and feats[i] is not None]
            if not train:
                continue
            net = (Mlp(hidden=0, seed=seed) if hidden == 0 else Mlp(seed=seed)).fit(
                np.stack([feats[i] for i in train]), y[train], len(grounds), np.array(train))
            use = [i for i in test if feats[i] is not None]
            if use:
                pred = net.log_proba(np.stack([feats[i] for i in use])).argmax(axis=1)
                right += int(np.sum(pred == y[use]))
                n += len(use)
        models[name] = {"logs": n, "per_log_accuracy": right / n if n else None,
                        "per_log_accuracy_counting_lost": right / len(logs) if logs else None}
    best = max(models.values(), key=lambda m: m["per_log_accuracy"] or 0.0)
    return {"window_s": window, "samples": samples, "rate_hz": rate, "logs": best["logs"],
            "per_log_accuracy": best["per_log_accuracy"], "models": models,
            "too_short": short}
