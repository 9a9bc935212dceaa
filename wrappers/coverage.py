"""Whether a steady marker lies inside what a static marker table covers (issue 16).

The table of one gait is read as a chain of markers: its entries and the straight segments
between them (the stiffness estimate interpolates along those segments, ``matchers``). A
marker's *table distance* is its Eq. 9 distance to the nearest point of the segment between
its two best entries (to the entry itself when the projection falls beyond it, or when the
gait has one entry). So a ground between two entries (an interpolated stiffness) is inside
the table; a ground beyond the end entries, or off the chain, is not.

"Far" uses the dynamic mode's novelty threshold (``TerrainClassifier._novelty_threshold``:
``novelty_rel`` x marker size + ``novelty_z`` x the Eq. 9 distance sensor noise alone
causes) plus ``novelty_z`` x the entries' own spread (``entry_spread``: how far the steady
markers an entry was averaged from lie from it). Nothing is tuned on a track.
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


def table_distance(marker: np.ndarray, markers: np.ndarray, eq9: np.ndarray
                   ) -> tuple[float, int, int]:
    """(distance, i, j): the Eq. 9 distance from ``marker`` (K, 4) to the segment between
    the two entries i, j of ``markers`` (E, K, 4) with the smallest ``eq9`` distances
    (j = i and the entry distance when E = 1)."""
    if len(markers) == 1:
        return float(eq9[0]), 0, 0
    i, j = (int(x) for x in np.argsort(eq9)[:2])
    a, ab = markers[i], markers[j] - markers[i]
    t = float(np.dot((marker - a).ravel(), ab.ravel()) / max(float(np.dot(ab.ravel(),
                                                                       ab.ravel())), 1e-300))
    t = min(max(t, 0.0), 1.0)
    return float(np.linalg.norm(marker - a - t * ab, axis=1).sum()), i, j
