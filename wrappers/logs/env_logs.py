"""Logs with the env's own channels, classified exactly as the terrain-label wrapper does.

A log with the channels of ``rhex_gym.bridge.walk_logs`` (hip angles and speeds with their clock
references, a phase channel and the gait columns) is cut back into the env's stride records
(a stride starts at the row where the phase wraps) and fed to a ``TerrainClassifier`` with a
gait-keyed ``MarkerTable``, so that it gets the wrapper's labels, not the generic markers of
``strides``.
"""

from __future__ import annotations

import numpy as np

from ..core.classifier import StrideLabel, TerrainClassifier
from ..core.table import MarkerTable
from .io import JointLog, LogError

ENV_CHANNELS = ("hip_angle_1", "hip_angle_2", "hip_speed_1", "hip_speed_2")


def is_env_log(log: JointLog) -> bool:
    """The log carries what the env's stride records hold (channels, references, phase,
    gait)."""
    if log.phase is None or log.gait is None or log.refs is None:
        return False
    if not all(c in log.names for c in ENV_CHANNELS):
        return False
    return not any(np.isnan(log.refs[:, log.names.index(c)]).any() for c in ENV_CHANNELS)


def missing_env_columns(log: JointLog) -> list[str]:
    """The columns of an env log that ``log`` lacks (``rhex_gym.bridge.walk_logs``' names)."""
    from .io import GAIT_COLUMNS, PHASE, REF_SUFFIX

    missing = [c for c in ENV_CHANNELS if c not in log.names]
    missing += [c + REF_SUFFIX for c in ENV_CHANNELS if c in log.names and (
        log.refs is None or np.isnan(log.refs[:, log.names.index(c)]).any())]
    missing += [PHASE] * (log.phase is None) + list(GAIT_COLUMNS) * (log.gait is None)
    return missing


def env_strides(log: JointLog) -> list[dict[str, np.ndarray]]:
    """The stride records (``info["stride"]``'s fields the classifier reads) of an env log."""
    if not is_env_log(log):
        raise LogError(f"{log.source}: not an env log: it lacks the columns "
                       f"{missing_env_columns(log)}")
    starts = np.concatenate([[0], np.flatnonzero(np.diff(log.phase) < 0) + 1, [len(log.t)]])
    col = {c: log.names.index(c) for c in ENV_CHANNELS}
    out = []
    for a, b in zip(starts[:-1], starts[1:], strict=True):
        if b - a < 2:
            continue

        def pair(kind: str, ref: bool, a=a, b=b):
            src = log.refs if ref else log.channels
            return src[a:b][:, [col[f"{kind}_1"], col[f"{kind}_2"]]]

        out.append({"t": log.t[a:b] - log.t[a], "phase": log.phase[a:b],
                    "hip_angle": pair("hip_angle", False), "ref_angle": pair("hip_angle", True),
                    "hip_speed": pair("hip_speed", False), "ref_speed": pair("hip_speed", True),
                    "gait": log.gait[a]})
    return out


def classify_env_log(log: JointLog, table: MarkerTable, **classifier_args) -> list[StrideLabel]:
    """The wrapper's per-stride answers for an env log (``TerrainClassifier`` in static mode
    unless ``classifier_args`` say otherwise)."""
    clf = TerrainClassifier(table, **classifier_args)
    return [clf.update(s) for s in env_strides(log)]
