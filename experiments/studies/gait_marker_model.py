"""Models of the steady marker over the gait box, for ``gait_model_study.py``.

Could a table built over many clocks of the continuous action box be interpolated to any
clock? Here a table's entries are read as samples of a map gait -> marker, one per ground,
and the map is interpolated to a held-out clock, whose steady markers are then matched
against the interpolated markers of every ground. The study's answer is no (a half of the
strides right); the wrapper simulates the entries of a new clock instead
(``rhex_gym.bridge.clock_entries``).

Gaits are scaled to [-1, 1]^4 over the range the table's gaits span. The interpolators
(``INTERPOLATORS``):

- ``rbf``: Gaussian-kernel ridge regression (a Gaussian process posterior mean), length
  scale and ridge chosen per ground by exact leave-one-out error;
- ``local``: local linear regression on the nearest table gaits with tricube weights;
- ``poly2``, ``poly3``: global polynomial ridge of degree 2 or 3.

Matching is Eq. 9, or (``lda``) a Gaussian classifier whose covariance is the interpolation
error itself (the leave-one-out residuals), so that directions the model gets wrong weigh
less.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

MIN_GAITS = 8  # a ground needs this many table gaits to be modelled
LOCAL_NEIGHBOURS = 24
RBF_SCALES = (0.35, 0.5, 0.7, 1.0, 1.4)  # length scales tried [scaled gait units]
RBF_RIDGES = (1e-6, 1e-4, 1e-2)  # ridge / kernel diagonal
POLY_RIDGE = 1e-3


def _eq9_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Eq. 9 distances between markers a (N, K, C) and b (N, K, C), row by row."""
    return np.linalg.norm(a - b, axis=2).sum(axis=1)


def _monomials(u: np.ndarray, degree: int) -> np.ndarray:
    """All monomials of u (N, D) up to ``degree``: (N, F)."""
    cols = [np.ones(len(u))]
    for d in range(1, degree + 1):
        for idx in itertools.combinations_with_replacement(range(u.shape[1]), d):
            cols.append(np.prod(u[:, idx], axis=1))
    return np.stack(cols, axis=1)


class _Poly:
    def __init__(self, degree: int):
        self.degree = degree

    def fit(self, u: np.ndarray, y: np.ndarray) -> _Poly:
        x = _monomials(u, self.degree)
        a = x.T @ x + POLY_RIDGE * len(u) * np.eye(x.shape[1])
        self.coef = np.linalg.solve(a, x.T @ y)
        hat = x @ np.linalg.solve(a, x.T)
        self.loo = (y - x @ self.coef) / (1.0 - np.diag(hat))[:, None]
        return self

    def predict(self, q: np.ndarray) -> np.ndarray:
        return (_monomials(q[None], self.degree) @ self.coef)[0]


class _Rbf:
    """Gaussian-kernel ridge: y(q) = mean + k(q, U) alpha, alpha = (K + r I)^-1 (y - mean)."""

    def fit(self, u: np.ndarray, y: np.ndarray) -> _Rbf:
        self.u, self.mean = u, y.mean(axis=0)
        yc = y - self.mean
        d2 = ((u[:, None, :] - u[None, :, :]) ** 2).sum(axis=2)
        best = None
        for scale in RBF_SCALES:
            kern = np.exp(-0.5 * d2 / scale ** 2)
            for ridge in RBF_RIDGES:
                inv = np.linalg.inv(kern + ridge * np.eye(len(u)))
                alpha = inv @ yc
                loo = alpha / np.diag(inv)[:, None]  # exact leave-one-out residuals
                err = float(np.sum(loo ** 2))
                if best is None or err < best[0]:
                    best = (err, scale, alpha, loo)
        _, self.scale, self.alpha, self.loo = best
        return self

    def predict(self, q: np.ndarray) -> np.ndarray:
        k = np.exp(-0.5 * ((self.u - q[None]) ** 2).sum(axis=1) / self.scale ** 2)
        return self.mean + k @ self.alpha


class _Local:
    """Tricube-weighted linear fit on the ``LOCAL_NEIGHBOURS`` nearest gaits."""

    def fit(self, u: np.ndarray, y: np.ndarray) -> _Local:
        self.u, self.y = u, y
        self.loo = np.array([y[i] - self._predict(u[i], exclude=i) for i in range(len(u))])
        return self

    def _predict(self, q: np.ndarray, exclude: int = -1) -> np.ndarray:
        r = np.linalg.norm(self.u - q[None], axis=1)
        if exclude >= 0:
            r[exclude] = np.inf
        n = min(LOCAL_NEIGHBOURS, int(np.isfinite(r).sum()))
        near = np.argsort(r)[:n]
        w = (1 - (r[near] / (1.01 * r[near].max() + 1e-12)) ** 3) ** 3
        x = np.concatenate([np.ones((n, 1)), self.u[near] - q[None]], axis=1)
        a = x.T @ (w[:, None] * x) + 1e-6 * np.eye(x.shape[1])
        return np.linalg.solve(a, x.T @ (w[:, None] * self.y[near]))[0]

    def predict(self, q: np.ndarray) -> np.ndarray:
        return self._predict(q)


INTERPOLATORS = {"rbf": _Rbf, "local": _Local, "poly2": lambda: _Poly(2),
                 "poly3": lambda: _Poly(3)}


class GaitMarkerModel:
    """Per ground, the steady marker as a function of the gait, from a table's entries.

    ``markers_at(gait)`` gives (terrain ids, markers (E, K, 4), stiffnesses, spreads): one
    interpolated entry per modelled ground. ``spreads`` are each ground's leave-one-out Eq. 9
    error (``loo_error``). Grounds with fewer than ``MIN_GAITS`` table gaits are left out."""

    def __init__(self, table, interpolator: str = "rbf"):
        if interpolator not in INTERPOLATORS:
            raise ValueError(f"interpolator must be one of {sorted(INTERPOLATORS)}, got "
                             f"{interpolator!r}")
        self.interpolator = interpolator
        gaits = np.array([e.gait for e in table.entries], dtype=np.float64).reshape(-1, 4)
        self.k = table.k
        self.low, self.high = gaits.min(axis=0), gaits.max(axis=0)
        self.terrain_ids, self.stiffness, self.models, self.loo_error = [], [], [], []
        for tid in table.terrain_ids:
            entries = [e for e in table.entries if e.terrain_id == tid]
            if len(entries) < MIN_GAITS:
                continue
            u = self.scale(np.array([e.gait for e in entries], dtype=np.float64))
            y = np.array([e.marker for e in entries]).reshape(len(entries), -1)
            model = INTERPOLATORS[interpolator]().fit(u, y)
            loo = model.loo.reshape(len(entries), self.k, -1)
            self.terrain_ids.append(tid)
            self.stiffness.append(entries[0].stiffness)
            self.models.append(model)
            self.loo_error.append(float(math.sqrt(np.mean(
                np.linalg.norm(loo, axis=2).sum(axis=1) ** 2))))
        self.stiffness = np.array(self.stiffness, dtype=np.float64)
        self.loo_error = np.array(self.loo_error, dtype=np.float64)

    def __len__(self) -> int:
        return len(self.terrain_ids)

    def scale(self, gaits: np.ndarray) -> np.ndarray:
        """Gaits (N, 4) -> [-1, 1]^4 over the table's span (a field the table does not vary
        maps to 0)."""
        span = np.where(self.high > self.low, self.high - self.low, 1.0)
        return np.where(self.high > self.low, 2 * (gaits - self.low) / span - 1, 0.0)

    def markers_at(self, gait) -> tuple[list[int], np.ndarray, np.ndarray, np.ndarray]:
        q = self.scale(np.asarray(gait, dtype=np.float64).reshape(1, 4))[0]
        markers = np.array([m.predict(q) for m in self.models]).reshape(len(self), self.k, -1)
        return list(self.terrain_ids), markers, self.stiffness.copy(), self.loo_error.copy()

    def inside(self, gait) -> bool:
        """Whether ``gait`` lies in the box the table's gaits span."""
        g = np.asarray(gait, dtype=np.float64).ravel()
        tol = 1e-6 * np.maximum(self.high - self.low, 1.0)
        return bool(np.all(g >= self.low - tol) and np.all(g <= self.high + tol))


def residual_precision(model: GaitMarkerModel, shrinkage: float = 0.2
                       ) -> tuple[np.ndarray, np.ndarray]:
    """(scale, precision) of the pooled leave-one-out residuals (flattened markers), with the
    covariance shrunk towards its mean diagonal: the ``lda`` matcher's metric."""
    r = np.concatenate([m.loo for m in model.models])
    scale = r.std(axis=0) + 1e-9
    z = r / scale
    cov = z.T @ z / len(z)
    d = cov.shape[0]
    cov = (1 - shrinkage) * cov + shrinkage * np.trace(cov) / d * np.eye(d)
    return scale, np.linalg.inv(cov)


def held_out_accuracy(model: GaitMarkerModel, test_table, matcher: str = "eq9") -> dict:
    """Classify every steady marker (the samples) of ``test_table``'s entries against the
    model's markers at that entry's gait, by Eq. 9 (``eq9``) or the residual metric
    (``lda``): the share right, and the median relative Eq. 9 error of the interpolated mean
    marker (error / marker size)."""
    right = total = 0
    rel = []
    if matcher == "lda":
        scale, precision = residual_precision(model)
    for e in test_table.entries:
        ids, markers, _, _ = model.markers_at(e.gait)
        if e.terrain_id not in ids:
            continue
        mine = markers[ids.index(e.terrain_id)]
        rel.append(float(np.linalg.norm(mine - e.marker, axis=1).sum()
                         / np.linalg.norm(e.marker, axis=1).sum()))
        samples = e.samples if len(e.samples) else e.marker[None]
        if matcher == "lda":
            diff = (samples.reshape(len(samples), 1, -1) - markers.reshape(1, len(ids), -1)) \
                / scale
            d = np.einsum("sti,ij,stj->st", diff, precision, diff)
        else:
            d = np.linalg.norm(markers[None] - samples[:, None], axis=3).sum(axis=2)
        right += int(np.sum(np.asarray(ids)[d.argmin(axis=1)] == e.terrain_id))
        total += len(samples)
    return {"strides": total, "right": right, "accuracy": right / total if total else math.nan,
            "median_relative_error": float(np.median(rel)) if rel else math.nan}
