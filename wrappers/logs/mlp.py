"""Learned classifiers with calibrated probabilities, trained in torch: the ``logistic`` and
``mlp`` matchers of log tables and the raw-window baselines (``baseline``).

A softmax classifier on standardised inputs: multinomial logistic regression (``hidden=0``)
or one hidden layer of tanh units, trained full-batch by L-BFGS (strong Wolfe line search)
for the mean cross-entropy plus an L2 penalty on the weights, from a seeded start, for a
fixed number of iterations. Probabilities are calibrated by temperature scaling (Guo et al.,
"On calibration of modern neural networks", ICML 2017): the net is trained on 80% of the
training groups (logs), the temperature T that minimises the cross-entropy of the other 20%
divides its logits, and the net is then trained on, warm-started, on every row
(``REFIT_ITERATIONS``). Scores are negative log posteriors, so that a log's strides add.

torch is imported only to train (``fit``); the trained weights are numpy arrays, and
``log_proba`` is numpy, so that a fitted table classifies without torch. Install torch with
``pip install "rhex_gym[train]"`` (or any CPU wheel of torch >= 2.3).

Settings: logistic regression's L2 (1e-4) and iterations (100) were chosen by a few trials
on kitt10's runs (L2 1e-5 to 1e-2, 100 to 300 iterations, by stride position, per log:
1e-3 lost 1.8 points clean, 1e-2 lost 7.5 on the noisy runs, 1e-5 and 300 iterations gained
0.3 clean at three times the cost);
the net's (32 tanh units, L2 1e-3) were not tuned. ``docs/offline_logs.md`` has what they
give on kitt10's runs (``experiments/kitt10.py``) and the development set
(``experiments/studies/log_dev_set.py``).
"""

from __future__ import annotations

import math

import numpy as np

HIDDEN = 32  # hidden units of ``mlp`` (0: logistic regression)
L2 = 1e-3  # weight penalty of the net, per unit of the mean cross-entropy
LOGISTIC_L2 = 1e-4  # the same for logistic regression
ITERATIONS = 100  # L-BFGS iterations on the 80% of the logs
REFIT_ITERATIONS = 30  # ... then on every row, warm-started
CALIBRATION_SHARE = 0.2  # of the groups held out to fit the temperature
TEMPERATURES = np.exp(np.linspace(math.log(0.1), math.log(1000.0), 121))
TORCH_HINT = 'the logistic and mlp matchers are trained in torch: pip install "rhex_gym[train]"'


def torch_available() -> bool:
    """torch can be imported (without importing it)."""
    import importlib.util

    return importlib.util.find_spec("torch") is not None


def require_torch():
    """torch, or an ImportError that says how to install it."""
    try:
        import torch
    except ImportError as e:  # pragma: no cover - torch is installed in CI
        raise ImportError(f"{TORCH_HINT} ({e})") from None
    return torch


class Mlp:
    """``fit(x, y, n_classes, groups)``; ``log_proba(x)``; deterministic for a seed.
    ``hidden``: tanh units (0: multinomial logistic regression); ``l2``: weight penalty per
    unit of mean cross-entropy (None: ``LOGISTIC_L2`` or ``L2``); ``iterations``: L-BFGS
    iterations of the first fit; ``seed``: the start and the calibration split."""

    def __init__(self, hidden: int = HIDDEN, l2: float | None = None,
                 iterations: int = ITERATIONS, seed: int = 0):
        self.hidden, self.seed, self.iterations = int(hidden), seed, int(iterations)
        self.l2 = (LOGISTIC_L2 if not hidden else L2) if l2 is None else float(l2)
        self.temperature = 1.0

    # -- training (torch) -------------------------------------------------------------------
    def _train(self, z: np.ndarray, y: np.ndarray, n_classes: int, iterations: int,
               start: list[np.ndarray] | None = None) -> list[np.ndarray]:
        torch = require_torch()
        gen = torch.Generator().manual_seed(self.seed)
        d = z.shape[1]
        shapes = ([(d, self.hidden), (self.hidden,)] if self.hidden else []) + \
            [(self.hidden or d, n_classes), (n_classes,)]
        if start is None:
            params = []
            for i, s in enumerate(shapes):
                if len(s) == 1:
                    params.append(torch.zeros(s, dtype=torch.float32))
                else:
                    gain = math.sqrt(1.0 / s[0]) if (self.hidden and i == 0) else 0.01
                    params.append(torch.randn(s, generator=gen, dtype=torch.float32) * gain)
        else:
            params = [torch.tensor(p, dtype=torch.float32) for p in start]
        for p in params:
            p.requires_grad_(True)
        xt = torch.tensor(z, dtype=torch.float32)
        yt = torch.tensor(y, dtype=torch.int64)
        opt = torch.optim.LBFGS(params, lr=1.0, max_iter=iterations, history_size=20,
                                line_search_fn="strong_wolfe")
        l2 = self.l2

        def closure():
            opt.zero_grad()
            loss = torch.nn.functional.cross_entropy(self._forward(torch, params, xt), yt)
            loss = loss + l2 * sum((p * p).sum() for p in params if p.dim() > 1)
            loss.backward()
            return loss

        opt.step(closure)
        return [p.detach().numpy().astype(np.float64) for p in params]

    def _forward(self, torch, params, x):
        if self.hidden:
            x = torch.tanh(x @ params[0] + params[1])
        return x @ params[-2] + params[-1]

    def _inputs(self, x: np.ndarray) -> np.ndarray:
        return (x - self.mean) / self.scale

    def _logits(self, params: list[np.ndarray], z: np.ndarray) -> np.ndarray:
        if self.hidden:
            z = np.tanh(z @ params[0] + params[1])
        return z @ params[-2] + params[-1]

    def fit(self, x: np.ndarray, y: np.ndarray, n_classes: int,
            groups: np.ndarray | None = None) -> Mlp:
        """x (N, D), y (N,) in 0 .. n_classes - 1; ``groups`` (N,): which log each row comes
        from, so that the calibration split holds out whole logs (None: each row its own).
        Without every class among the 80%, the net trains on all rows, uncalibrated."""
        y = np.asarray(y, dtype=np.int64)
        groups = np.arange(len(y)) if groups is None else np.asarray(groups)
        held = held_groups(groups, self.seed, y)
        if held.any() and (~held).any() and len(np.unique(y[~held])) == n_classes:
            self.fit_held(x, y, n_classes, held)
            return self.refit(x, y)
        self._standardise(x, n_classes)  # too few logs to hold some out: uncalibrated
        self.params = self._train(self._inputs(np.asarray(x, np.float64)), y, n_classes,
                                  self.iterations)
        return self

    def _standardise(self, x: np.ndarray, n_classes: int) -> None:
        x = np.asarray(x, dtype=np.float64)
        self.n_classes = int(n_classes)
        self.mean = x.mean(axis=0)
        self.scale = x.std(axis=0) + 1e-9

    def fit_held(self, x: np.ndarray, y: np.ndarray, n_classes: int,
                 held: np.ndarray, max_rows: int | None = None) -> np.ndarray:
        """Train on the rows not ``held`` (at most ``max_rows`` of them, drawn by the seed),
        fit the temperature on the ``held`` rows; their calibrated log posteriors (held
        rows, n_classes), for a choice among matchers."""
        self._standardise(x, n_classes)
        z = self._inputs(np.asarray(x, dtype=np.float64))
        y = np.asarray(y, dtype=np.int64)
        train = np.flatnonzero(~held)
        if max_rows is not None and len(train) > max_rows:
            train = np.sort(np.random.default_rng(self.seed).choice(train, max_rows,
                                                                     replace=False))
        self.params = self._train(z[train], y[train], n_classes, self.iterations)
        logits = self._logits(self.params, z[held])
        self.temperature = best_temperature(logits, y[held])
        return _log_softmax(logits / self.temperature)

    def refit(self, x: np.ndarray, y: np.ndarray) -> Mlp:
        """After ``fit_held``: train on every row, warm-started, keeping the temperature."""
        z = self._inputs(np.asarray(x, dtype=np.float64))
        self.params = self._train(z, np.asarray(y, np.int64), self.n_classes,
                                  REFIT_ITERATIONS, start=self.params)
        return self

    def log_proba(self, x: np.ndarray) -> np.ndarray:
        """(N, n_classes) calibrated log posteriors of rows x (N, D) (numpy)."""
        logits = self._logits(self.params, self._inputs(np.atleast_2d(x))) / self.temperature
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
