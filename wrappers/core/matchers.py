"""Matching a stride marker against table entries.

- ``TemplateMatcher``: the paper's Eq. 9, s_j = sum_k ||m(t_k) - m_j(t_k)||_2, label argmin.
- ``LdaMatcher``: linear discriminant analysis on the flattened markers, trained on the
  entries' steady markers with sensor-noise augmentation (``markers.marker_noise``) at several
  levels, with a shrunk pooled covariance. It learns which parts of the stride carry the ground
  and which carry noise, which Eq. 9 weighs alike.

Both give scores per entry (lower is better) and a margin in [0, 1]; the stiffness
interpolation is shared.
"""

from __future__ import annotations

import math

import numpy as np

from .markers import marker_distances, marker_noise


def distance_margin(scores: np.ndarray, order: np.ndarray | None = None) -> float:
    """(s_second - s_best) / s_second in [0, 1] for distances: 0 ambiguous, 1 clear-cut
    (``order``: an argsort of ``scores``, when the caller has one)."""
    if len(scores) < 2:
        return 1.0
    a, b = (scores[order[0]], scores[order[1]]) if order is not None else \
        np.partition(scores, 1)[:2]
    return float((b - a) / b) if b > 0 else 0.0


def interpolate_stiffness(marker: np.ndarray, markers: np.ndarray, stiffness: np.ndarray,
                          scores: np.ndarray) -> float:
    """Continuous stiffness estimate [N/m] between the two best entries with known stiffness.

    The marker is projected on the segment between their markers; log k is interpolated
    linearly along it (markers move about linearly in log k over Table I, see
    tests/test_physics.py). Outside the segment the estimate is the nearer entry's stiffness.
    """
    return stiffness_estimate(marker, markers, stiffness, scores)[0]


def stiffness_estimate(marker: np.ndarray, markers: np.ndarray, stiffness: np.ndarray,
                       scores: np.ndarray, pairs: dict | None = None,
                       order: np.ndarray | None = None) -> tuple[float, float]:
    """``interpolate_stiffness`` and its overshoot: the Eq. 9 length [same units as Eq. 9] by
    which the marker's projection lies beyond the end of the segment (0 inside it; the
    marker's whole Eq. 9 distance when only one entry has a known stiffness). ``pairs``: a
    dict kept with ``markers`` and ``stiffness`` (the classifier keeps one per gait), where
    what depends on the entries alone is kept between calls; ``order``: a stable argsort of
    ``scores``, when the caller has one."""
    known = pairs.get("known") if pairs is not None else None
    if known is None:
        known = np.flatnonzero(np.isfinite(stiffness))
        if pairs is not None:
            pairs["known"] = known
    if len(known) == 0:
        return math.nan, 0.0
    if len(known) == 1:
        return float(stiffness[known[0]]), float(scores[known[0]])
    if order is not None and len(known) == len(scores):
        i, j = int(order[0]), int(order[1])
    else:
        i, j = (int(x) for x in known[np.argsort(scores[known], kind="stable")[:2]])
    pair = pairs.get((i, j)) if pairs is not None else None
    if pair is None:
        a, b = markers[i].ravel(), markers[j].ravel()
        ab = b - a
        span = float(np.linalg.norm((markers[j] - markers[i]), axis=1).sum())  # Eq. 9, a to b
        pair = (a, ab, max(np.dot(ab, ab), 1e-300), span)
        if pairs is not None:
            pairs[i, j] = pair
    a, ab, ab2, span = pair
    raw = float(np.dot(marker.ravel() - a, ab) / ab2)
    t = min(max(raw, 0.0), 1.0)
    est = float(math.exp((1 - t) * math.log(stiffness[i]) + t * math.log(stiffness[j])))
    return est, abs(raw - t) * span


class TemplateMatcher:
    name = "template"

    def fit(self, markers: np.ndarray, samples: list[np.ndarray], gait_periods: list[float],
            sample_period: float) -> TemplateMatcher:
        self.markers = np.asarray(markers)
        return self

    def scores(self, marker: np.ndarray) -> np.ndarray:
        return marker_distances(marker, self.markers)

    @staticmethod
    def margin(scores: np.ndarray, order: np.ndarray | None = None) -> float:
        return distance_margin(scores, order)


def ledoit_wolf(x: np.ndarray) -> float:
    """The shrinkage intensity in [0, 1] towards a scaled identity of the covariance of the
    centred rows x (N, D) that minimises the expected squared error (Ledoit and Wolf, "A
    well-conditioned estimator for large-dimensional covariance matrices", J. Multivariate
    Anal. 88, 2004, Lemma 3.2 and Theorem 3.1)."""
    n, d = x.shape
    s = x.T @ x / n
    mu = np.trace(s) / d
    delta2 = (np.sum(s * s) - 2 * mu * np.trace(s) + mu * mu * d) / d  # ||S - mu I||^2 / d
    beta2 = (np.sum(np.sum(x * x, axis=1) ** 2) - n * np.sum(s * s)) / (n * n * d)
    return float(min(1.0, max(0.0, min(beta2, delta2) / delta2))) if delta2 > 0 else 1.0


class LdaMatcher:
    """Shrinkage LDA; scores are negative log posteriors (equal priors) up to a constant.
    ``shrinkage``: a fixed intensity, or "ledoit-wolf" for the one the data call for
    (``ledoit_wolf``)."""

    name = "learned"

    def __init__(self, noise_levels: tuple[float, ...] = (0.0, 0.001, 0.002, 0.005),
                 draws: int = 24, shrinkage: float = 0.2, seed: int = 0):
        self.noise_levels, self.draws, self.shrinkage, self.seed = \
            noise_levels, draws, shrinkage, seed

    def fit(self, markers: np.ndarray, samples: list[np.ndarray], gait_periods: list[float],
            sample_period: float) -> LdaMatcher:
        rng = np.random.default_rng(self.seed)
        markers = np.asarray(markers)
        n_entries, k, c = markers.shape
        xs, ys = [], []
        for j in range(n_entries):
            base = samples[j] if len(samples[j]) else markers[j][None]
            n_samples = round(gait_periods[j] / sample_period)
            for sigma in self.noise_levels:
                pick = base[rng.integers(len(base), size=self.draws)]
                noise = marker_noise(rng, n_samples, k, sigma, sample_period, self.draws) \
                    if sigma > 0 else 0.0
                xs.append((pick + noise).reshape(self.draws, -1))
                ys.append(np.full(self.draws, j))
        return self.fit_samples(np.concatenate(xs), np.concatenate(ys), n_entries)

    def fit_samples(self, x: np.ndarray, y: np.ndarray, n_entries: int) -> LdaMatcher:
        """Fit on flattened markers x (N, D) of entries y (N,) in 0 .. n_entries - 1."""
        self.scale = x.std(axis=0) + 1e-9
        z = x / self.scale
        self.means = np.array([z[y == j].mean(axis=0) for j in range(n_entries)])
        resid = z - self.means[y]
        cov = resid.T @ resid / max(1, len(z) - n_entries)
        d = cov.shape[0]
        if self.shrinkage == "ledoit-wolf":
            self.shrinkage_used = ledoit_wolf(resid)
        else:
            self.shrinkage_used = float(self.shrinkage)
        lam = self.shrinkage_used
        cov = (1 - lam) * cov + lam * np.trace(cov) / d * np.eye(d)
        self.precision_means = np.linalg.solve(cov, self.means.T).T  # (E, D)
        self.offsets = 0.5 * np.einsum("ed,ed->e", self.means, self.precision_means)
        return self

    def scores(self, marker: np.ndarray) -> np.ndarray:
        z = marker.ravel() / self.scale
        return self.offsets - self.precision_means @ z

    @staticmethod
    def margin(scores: np.ndarray, order: np.ndarray | None = None) -> float:
        """Posterior probability of the best entry minus that of the second (``order`` is
        not needed)."""
        if len(scores) < 2:
            return 1.0
        p = np.exp(-(scores - scores.min()))
        p /= p.sum()
        a, b = np.sort(p)[::-1][:2]
        return float(a - b)


MATCHERS = {"template": TemplateMatcher, "learned": LdaMatcher}


def make_matcher(name: str):
    try:
        return MATCHERS[name]()
    except KeyError:
        raise ValueError(f"matcher must be one of {sorted(MATCHERS)}, got {name!r}") from None
