"""The dynamic-coupling terrain classifier (Komsuoglu 2010, Sections II, IV, V), pure numpy,
and its Gymnasium observation wrapper. Nothing here imports pymunk or reads the true terrain."""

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
           "gap_fill", "marker_distances", "poincare_distance", "stride_marker"]
