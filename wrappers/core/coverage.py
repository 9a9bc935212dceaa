"""Whether a steady marker lies inside what a static marker table covers (issue 16).

The table of one gait is read as a chain of markers: its entries and the straight segments
between them (the stiffness estimate interpolates along those segments, ``matchers``). A
marker's *table distance* is its Eq. 9 distance to the nearest point of the segment between
its two best entries (to the entry itself when the projection falls beyond it, or when the
gait has one entry). So a ground between two entries (an interpolated stiffness) is inside
the table; a ground beyond the end entries, or off the chain, is not.

"Far" (``unknown_limit``) is derived from the statistics of Eq. 9 under sensor noise, nothing
is tuned on a track. Per bin k, a known ground may lie ``l_k = novelty_rel ||p_k|| +
novelty_z spread / K`` from its chain point p (the noise-free allowance: modelling error, 5%
of the marker, plus the entries' own sample spread). Sensor noise adds a zero-mean vector n_k
of mean square s^2 (one noisy marker against a noise-free table entry: the tables are built
without noise, ``rhex_gym.bridge.marker_tables``). Its two hip-speed components dominate (angle
variance / speed variance = T^2 / 2), so ||n_k|| is a Rayleigh norm: E||n_k|| = sqrt(pi/4) s,
and E||l_k + n_k|| = sqrt(l_k^2 + (pi/4) s^2) within 1% for every l_k (exact at both ends;
the quadrature is per bin because noise fills every bin while the allowance follows the
marker's shape). The table distance is a sum of K such norms; its standard deviation is
largest at l = 0: var ||n_k|| = (1 - pi/4) s^2, and neighbouring bins share an encoder reading
(speed correlation -1/2, norm correlation ``NEIGHBOUR_CORR`` = 0.233), so
sd = sqrt((1 - pi/4)(K + 2 (K - 1) NEIGHBOUR_CORR)) s. The limit is the mean plus novelty_z sd:

    limit = sum_k sqrt(l_k^2 + (pi/4) s^2) + novelty_z sqrt((1 - pi/4)(K + 2 (K - 1) rho)) s

(rho = ``NEIGHBOUR_CORR``). Without noise it is the noise-free allowance sum_k l_k. A ground
is told from the table per stride only when its own per-bin offset lifts the sum by more than
that margin: with the default gait and table, the 100000 N/m ground (noise-free table
distance 11.9) is unknown at 0.5 mrad but lost in the noise from 2 mrad
(``experiments/studies/unknown_ground.py``).
"""

from __future__ import annotations

import math

import numpy as np


def entry_spread(marker: np.ndarray, samples: np.ndarray) -> float:
    """RMS Eq. 9 distance of an entry's steady markers ``samples`` (S, K, 4) to its mean
    marker (K, 4); 0 when the entry keeps no samples."""
    if len(samples) == 0:
        return 0.0
    d = np.linalg.norm(np.asarray(samples) - marker[None], axis=2).sum(axis=1)
    return float(math.sqrt(np.mean(d ** 2)))


def nearest_point(marker: np.ndarray, markers: np.ndarray, eq9: np.ndarray
                  ) -> tuple[np.ndarray, int, int]:
    """(p, i, j): the point p (K, 4) nearest to ``marker`` (K, 4) on the segment between the
    two entries i, j of ``markers`` (E, K, 4) with the smallest ``eq9`` distances (the entry
    itself, j = i, when E = 1)."""
    if len(markers) == 1:
        return markers[0], 0, 0
    i, j = (int(x) for x in np.argsort(eq9)[:2])
    a, ab = markers[i], markers[j] - markers[i]
    t = float(np.dot((marker - a).ravel(), ab.ravel()) / max(float(np.dot(ab.ravel(),
                                                                       ab.ravel())), 1e-300))
    t = min(max(t, 0.0), 1.0)
    return a + t * ab, i, j


def table_distance(marker: np.ndarray, markers: np.ndarray, eq9: np.ndarray
                   ) -> tuple[float, int, int]:
    """(distance, i, j): the Eq. 9 distance from ``marker`` (K, 4) to ``nearest_point``."""
    p, i, j = nearest_point(marker, markers, eq9)
    return float(np.linalg.norm(marker - p, axis=1).sum()), i, j


def _rayleigh_norm_corr(rho: float) -> float:
    """Correlation of |Z1| and |Z2| for circular complex Gaussians of correlation ``rho``:
    E|Z1||Z2| = (pi/4) E|Z|^2 2F1(-1/2, -1/2; 1; rho^2), var |Z| = (1 - pi/4) E|Z|^2."""
    x, term, f = rho * rho, 1.0, 1.0
    for n in range(60):  # the 2F1 series; x <= 1/4 here, so 60 terms are exact to 1e-30
        term *= (n - 0.5) ** 2 / (n + 1) ** 2 * x
        f += term
    return (math.pi / 4) * (f - 1.0) / (1.0 - math.pi / 4)


# Neighbouring bins' speed noise (nu_end - nu_start) / (w T) shares one encoder reading:
# correlation -1/2, so their noise norms correlate by this much (0.233)
NEIGHBOUR_CORR = _rayleigh_norm_corr(0.5)


def bin_noise(noise_eq9: float, k: int, strides: int = 1) -> float:
    """s: RMS per-bin norm of a noisy marker's noise against a noise-free table entry, from
    ``classifier.noise_eq9`` (the expected Eq. 9 distance between *two* noisy markers, K bins:
    one marker has 1/sqrt(2) of it); a marker averaged over ``strides`` strides has
    1/sqrt(strides) of that."""
    return noise_eq9 / (k * math.sqrt(2.0 * max(strides, 1)))


def unknown_limit(point: np.ndarray, spread: float, s: float, rel: float, z: float) -> float:
    """The table distance beyond which a steady marker is not a ground of the table (module
    docstring): ``point`` (K, 4) the nearest chain point, ``spread`` the entries' Eq. 9
    sample spread, ``s`` the per-bin noise (``bin_noise``), ``rel`` and ``z`` the classifier's
    novelty_rel and novelty_z."""
    k = len(point)
    allow = rel * np.linalg.norm(point, axis=1) + z * spread / k
    sd = s * math.sqrt((1 - math.pi / 4) * (k + 2 * NEIGHBOUR_CORR * (k - 1)))
    return float(np.sqrt(allow ** 2 + (math.pi / 4) * s * s).sum() + z * sd)
