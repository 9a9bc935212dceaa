"""The dynamic-coupling terrain classifier (Komsuoglu 2010, Sections II, IV, V) and its
wrappers.

- ``core/``: the classifier, pure numpy (markers, the Poincare steady test, tables, matchers);
- ``gym/``: ``TerrainLabelObservation``, its vector form and the SB3 adapter;
- ``logs/``: the classifier on any robot's joint logs (``rhex-logs``);
- ``tables/``: the shipped marker tables.

Nothing here imports pymunk or reads the true terrain; for a clock a table lacks, the
Gymnasium wrappers ask ``rhex_gym.bridge`` to simulate its entries.
"""

from importlib.metadata import PackageNotFoundError, version

from .core.classifier import StrideLabel, TerrainClassifier, gap_fill
from .core.markers import add_sensor_noise, marker_distances, poincare_distance, stride_marker
from .core.poincare import SteadyDetector
from .core.table import MarkerTable, TableEntry, TableError
from .gym.observation import TerrainLabelObservation

try:  # one distribution ships both packages
    __version__ = version("rhex_gym")
except PackageNotFoundError:  # pragma: no cover - a source tree, not installed
    __version__ = "0+unknown"

__all__ = ["__version__", "MarkerTable", "SteadyDetector", "StrideLabel", "TableEntry",
           "TableError", "TerrainClassifier", "TerrainLabelObservation", "add_sensor_noise",
           "gap_fill", "marker_distances", "poincare_distance", "stride_marker",
           "VectorTerrainLabelObservation", "VectorHistoryObservation", "SB3VecEnv"]

_LAZY = {"VectorTerrainLabelObservation": "vector_observation",
         "VectorHistoryObservation": "vector_history", "SB3VecEnv": "sb3_vec_env"}


def __getattr__(name):
    """The vector wrappers, imported when first used (SB3's adapter imports SB3)."""
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".gym.{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'wrappers' has no attribute {name!r}")
