"""A small feed-forward classifier with calibrated probabilities, in numpy: the ``mlp``
matcher of log tables and the raw-window baseline (``baseline``).

One hidden layer of ReLU units (none: multinomial logistic regression) on standardised
inputs, trained by Adam on minibatches for the cross-entropy with an L2 penalty, from a
seeded start, for a fixed number of epochs. Probabilities are calibrated by temperature
scaling (Guo et al., "On calibration of modern neural networks", ICML 2017): the net is
trained on 80% of the training groups (logs), and the temperature T that minimises the
cross-entropy of the other 20% divides its logits. Scores are negative log posteriors, so
that a log's strides add.

The settings (64 units, 20 epochs of minibatches of 256, L2 0.01, learning rate 0.003,
inputs standardised, not whitened) were chosen by a few trials on the development set of
``rhex_gym.bridge.run_logs``; what the net then gives there and on synthetic logs of 18 channels is
in ``docs/offline_logs.md`` (``results/log_dev_set.json``, ``results/benchmark_logs.json``).
"""

from __future__ import annotations

import math

import numpy as np

HIDDEN = 64  # hidden units (0: logistic regression)
L2 = 1e-2  # weight penalty per unit of the mean cross-entropy
EPOCHS = 20
BATCH = 256
LEARNING_RATE = 3e-3
CALIBRATION_SHARE = 0.2  # of the groups held out to fit the temperature
TEMPERATURES = np.exp(np.linspace(math.log(0.1), math.log(1000.0), 121))


class Mlp:
    """``fit(x, y, n_classes, groups)``; ``log_proba(x)``; deterministic for a seed."""

    def __init__(self, hidden: int = HIDDEN, l2: float = L2, epochs: int = EPOCHS,
                 learning_rate: float = LEARNING_RATE, seed: int = 0, batch: int = BATCH):
        self.hidden, self.l2, self.epochs, self.lr, self.seed = \
            hidden, l2, epochs, learning_rate, seed
        self.batch = batch
        self.temperature = 1.0

    # -- training -------------------------------------------------------------------------
    def _train(self, x: np.ndarray, y: np.ndarray, n_classes: int) -> list[np.ndarray]:
        rng = np.random.default_rng(self.seed)
        z = self._inputs(x)
        d = z.shape[1]
        params = []
        if self.hidden:
            params += [rng.standard_normal((d, self.hidden)) * math.sqrt(2.0 / d),
                       np.zeros(self.hidden)]
            d = self.hidden
        params += [rng.standard_normal((d, n_classes)) * 0.01, np.zeros(n_classes)]
        m = [np.zeros_like(p) for p in params]
        v = [np.zeros_like(p) for p in params]
        target = np.eye(n_classes)[y]
        n = len(z)
        it = 0
        for _ in range(self.epochs):
            order = rng.permutation(n)
            for lo in range(0, n, self.batch):
                rows = order[lo:lo + self.batch]
                zb = z[rows]
                h, pre = self._hidden(params, zb)
                g = (_softmax(h @ params[-2] + params[-1]) - target[rows]) / len(rows)
                grads = [h.T @ g + self.l2 * params[-2], g.sum(axis=0)]
                if self.hidden:
                    gh = (g @ params[-2].T) * (pre > 0)
                    grads = [zb.T @ gh + self.l2 * params[0], gh.sum(axis=0), *grads]
                it += 1
                for i, gr in enumerate(grads):
                    m[i] = 0.9 * m[i] + 0.1 * gr
                    v[i] = 0.999 * v[i] + 0.001 * gr * gr
                    step = (m[i] / (1 - 0.9 ** it)) / (np.sqrt(v[i] / (1 - 0.999 ** it)) + 1e-8)
                    params[i] = params[i] - self.lr * step
        return params

    def _inputs(self, x: np.ndarray) -> np.ndarray:
        return (x - self.mean) / self.scale

    def _hidden(self, params: list[np.ndarray], z: np.ndarray):
        if not self.hidden:
            return z, None
        pre = z @ params[0] + params[1]
        return np.maximum(pre, 0.0), pre

    def _logits(self, params: list[np.ndarray], x: np.ndarray) -> np.ndarray:
        h, _ = self._hidden(params, self._inputs(x))
        return h @ params[-2] + params[-1]

    def fit(self, x: np.ndarray, y: np.ndarray, n_classes: int,
            groups: np.ndarray | None = None) -> Mlp:
        """x (N, D), y (N,) in 0 .. n_classes - 1; ``groups`` (N,): which log each row comes
        from, so that the calibration split holds out whole logs (None: each row its own).
        Without every class among the 80%, the net trains on all rows, uncalibrated."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.int64)
        self.n_classes = int(n_classes)
        self.mean = x.mean(axis=0)
        self.scale = x.std(axis=0) + 1e-9
        groups = np.arange(len(x)) if groups is None else np.asarray(groups)
        held = held_groups(groups, self.seed, y)
        if held.any() and (~held).any() and len(np.unique(y[~held])) == n_classes:
            params = self._train(x[~held], y[~held], n_classes)
            self.temperature = best_temperature(self._logits(params, x[held]), y[held])
            self.params = params
        else:  # too few logs to hold some out: uncalibrated (T = 1)
            self.params = self._train(x, y, n_classes)
        return self

    def log_proba(self, x: np.ndarray) -> np.ndarray:
        """(N, n_classes) calibrated log posteriors of rows x (N, D)."""
        logits = self._logits(self.params, np.atleast_2d(x)) / self.temperature
        return _log_softmax(logits)


def held_groups(groups: np.ndarray, seed: int, y: np.ndarray | None = None) -> np.ndarray:
    """Rows of the ``CALIBRATION_SHARE`` of the groups (logs) held out to calibrate: drawn
    within each class of ``y`` (a group's class: that of its first row), so that every class
    keeps logs on both sides when it has two or more."""
    rng = np.random.default_rng(seed + 1)
    names, first = np.unique(groups, return_index=True)
    classes = np.zeros(len(names), np.int64) if y is None else np.asarray(y)[first]
    held = []
    for c in np.unique(classes):
        mine = names[classes == c]
        take = min(len(mine) - 1, int(round(CALIBRATION_SHARE * len(mine))))
        held += list(rng.permutation(mine)[:max(0, take)])
    return np.isin(groups, np.array(held, dtype=groups.dtype))


def best_temperature(logits: np.ndarray, y: np.ndarray) -> float:
    """The T of ``TEMPERATURES`` that minimises the cross-entropy of logits / T on y."""
    losses = [-np.mean(_log_softmax(logits / t)[np.arange(len(y)), y]) for t in TEMPERATURES]
    return float(TEMPERATURES[int(np.argmin(losses))])


def _log_softmax(logits: np.ndarray) -> np.ndarray:
    z = logits - logits.max(axis=1, keepdims=True)
    return z - np.log(np.exp(z).sum(axis=1, keepdims=True))


def _softmax(logits: np.ndarray) -> np.ndarray:
    return np.exp(_log_softmax(logits))
