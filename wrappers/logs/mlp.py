"""A small feed-forward classifier with calibrated probabilities, in numpy: the ``mlp``
matcher of log tables and the raw-window baseline (``baseline``).

One hidden layer of ReLU units (none: multinomial logistic regression) on standardised
inputs, trained full-batch by Adam on the cross-entropy with an L2 penalty, from a seeded
start, for a fixed number of epochs. Probabilities are calibrated by temperature scaling
(Guo et al., "On calibration of modern neural networks", ICML 2017): the net is first
trained on 80% of the training groups (logs), the temperature T that minimises the
cross-entropy of the other 20% is found, and the net is trained again on everything and
divides its logits by T. Scores are negative log posteriors, so that a log's strides add.
"""

from __future__ import annotations

import math

import numpy as np

HIDDEN = 64  # hidden units (0: logistic regression)
L2 = 1e-2  # weight penalty per unit of the mean cross-entropy
EPOCHS = 300
LEARNING_RATE = 0.01
CALIBRATION_SHARE = 0.2  # of the groups held out to fit the temperature
TEMPERATURES = np.exp(np.linspace(math.log(0.25), math.log(20.0), 61))


class Mlp:
    """``fit(x, y, n_classes, groups)``; ``log_proba(x)``; deterministic for a seed."""

    def __init__(self, hidden: int = HIDDEN, l2: float = L2, epochs: int = EPOCHS,
                 learning_rate: float = LEARNING_RATE, seed: int = 0):
        self.hidden, self.l2, self.epochs, self.lr, self.seed = \
            hidden, l2, epochs, learning_rate, seed
        self.temperature = 1.0

    # -- training -------------------------------------------------------------------------
    def _train(self, x: np.ndarray, y: np.ndarray, n_classes: int) -> list[np.ndarray]:
        rng = np.random.default_rng(self.seed)
        z = (x - self.mean) / self.scale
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
        for it in range(1, self.epochs + 1):
            h, pre = self._hidden(params, z)
            p = _softmax(h @ params[-2] + params[-1])
            g = (p - target) / n
            grads = [h.T @ g + self.l2 * params[-2], g.sum(axis=0)]
            if self.hidden:
                gh = (g @ params[-2].T) * (pre > 0)
                grads = [z.T @ gh + self.l2 * params[0], gh.sum(axis=0), *grads]
            for i, gr in enumerate(grads):
                m[i] = 0.9 * m[i] + 0.1 * gr
                v[i] = 0.999 * v[i] + 0.001 * gr * gr
                step = (m[i] / (1 - 0.9 ** it)) / (np.sqrt(v[i] / (1 - 0.999 ** it)) + 1e-8)
                params[i] = params[i] - self.lr * step
        return params

    def _hidden(self, params: list[np.ndarray], z: np.ndarray):
        if not self.hidden:
            return z, None
        pre = z @ params[0] + params[1]
        return np.maximum(pre, 0.0), pre

    def _logits(self, params: list[np.ndarray], x: np.ndarray) -> np.ndarray:
        h, _ = self._hidden(params, (x - self.mean) / self.scale)
        return h @ params[-2] + params[-1]

    def fit(self, x: np.ndarray, y: np.ndarray, n_classes: int,
            groups: np.ndarray | None = None) -> Mlp:
        """x (N, D), y (N,) in 0 .. n_classes - 1; ``groups`` (N,): which log each row comes
        from, so that the calibration split holds out whole logs (None: each row its own)."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.int64)
        self.n_classes = int(n_classes)
        self.mean = x.mean(axis=0)
        self.scale = x.std(axis=0) + 1e-9
        groups = np.arange(len(x)) if groups is None else np.asarray(groups)
        held = _held_groups(groups, self.seed)
        if held.any() and (~held).any() and len(np.unique(y[~held])) == n_classes:
            params = self._train(x[~held], y[~held], n_classes)
            self.temperature = best_temperature(self._logits(params, x[held]), y[held])
        self.params = self._train(x, y, n_classes)
        return self

    def log_proba(self, x: np.ndarray) -> np.ndarray:
        """(N, n_classes) calibrated log posteriors of rows x (N, D)."""
        logits = self._logits(self.params, np.atleast_2d(x)) / self.temperature
        return _log_softmax(logits)


def _held_groups(groups: np.ndarray, seed: int) -> np.ndarray:
    names = np.unique(groups)
    rng = np.random.default_rng(seed + 1)
    held = rng.permutation(len(names))[:int(round(CALIBRATION_SHARE * len(names)))]
    return np.isin(groups, names[held])


def best_temperature(logits: np.ndarray, y: np.ndarray) -> float:
    """The T of ``TEMPERATURES`` that minimises the cross-entropy of logits / T on y."""
    losses = [-np.mean(_log_softmax(logits / t)[np.arange(len(y)), y]) for t in TEMPERATURES]
    return float(TEMPERATURES[int(np.argmin(losses))])


def _log_softmax(logits: np.ndarray) -> np.ndarray:
    z = logits - logits.max(axis=1, keepdims=True)
    return z - np.log(np.exp(z).sum(axis=1, keepdims=True))


def _softmax(logits: np.ndarray) -> np.ndarray:
    return np.exp(_log_softmax(logits))
