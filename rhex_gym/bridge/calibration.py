"""A marker table calibrated for one robot, from its own walks on known grounds (paper
Section IV-A: the static table is built by walking the robot on each ground).

For each (gait, ground) the robot walks a long stretch of that ground from a fresh start; the
operator knows the ground, nothing else comes from the simulator: the entry is the mean of
the first ``strides`` steady markers of the stride traces the robot measured
(``info["stride"]``, with the env's sensor model), steady by the classifier's own test
(``poincare.SteadyDetector``, three steady strides running before the first kept, as
``marker_tables.build_entry``). The cost is the strides walked, transients included. A gait
that falls on a ground, or has no steady stride within ``max_strides``, gets no entry there.
Every walk of one calibration starts from the same seed, so its entries share one draw of
the hips' zero offsets (a real robot's offsets are fixed too; an episode of the env draws anew).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from wrappers.core.markers import DEFAULT_K, stride_marker
from wrappers.core.poincare import SteadyDetector
from wrappers.core.table import MarkerTable, TableEntry

from ..env import BipedRHexEnv
from ..world.grounds import GROUNDS
from ..world.params import RobotParams, SimParams
from ..world.variation import fixed_values
from .marker_tables import resolve_gait, table_metadata

CALIBRATION_LENGTH = 1000.0  # [m] of each ground: never reached in max_strides


def calibration_entry(gait: str, ground: dict, robot: RobotParams, strides: int,
                      sensor: Any = None, k: int = DEFAULT_K, seed: int = 0,
                      max_strides: int = 200, sim: SimParams | None = None
                      ) -> tuple[np.ndarray | None, int]:
    """(steady markers (strides, k, 4) or None, strides walked) of one gait on one ground."""
    env = BipedRHexEnv(track=[{"length": CALIBRATION_LENGTH, **ground}], gaits=[gait],
                       robot=robot, sensor=sensor, sim=sim, stall_time=0.0)
    env.reset(seed=seed)
    detector = SteadyDetector()
    run, markers = 0, []
    for walked in range(1, max_strides + 1):
        *_, term, trunc, info = env.step(0)
        if term or info["diverged"]:
            return None, walked
        steady = detector.update(info["stride"]).steady
        run = run + 1 if steady else 0
        if run > 3:
            markers.append(stride_marker(info["stride"], k))
            if len(markers) == strides:
                return np.array(markers), walked
    return None, max_strides


def calibration_robot(robot: Any) -> RobotParams | None:
    """``calibrate``'s ``robot``: a ``RobotParams``, None (the nominal robot) or a mapping of
    the fields that differ from the nominal robot; anything else is refused by name."""
    if robot is None or isinstance(robot, RobotParams):
        return robot
    if not isinstance(robot, dict):
        raise TypeError(f"calibrate: robot must be a RobotParams, a dict of its fields or "
                        f"None, got {type(robot).__name__}")
    nominal = RobotParams()
    return dataclasses.replace(nominal, **fixed_values(robot, nominal, "calibrate: robot"))


def terrain_id(name: str, names: list[str]) -> int:
    """A ground's terrain id: its place in ``grounds.GROUNDS`` for a library ground (the
    shipped tables' ids, so that a label policy's one-hot slots mean the same grounds), after
    them in ``names``' order for another."""
    library = list(GROUNDS)
    if name in library:
        return library.index(name)
    return len(library) + [n for n in names if n not in library].index(name)


def calibrate(grounds: dict[str, dict], gaits: list[str], robot: RobotParams | None = None,
              strides: int = 16, sensor: Any = None, k: int = DEFAULT_K, seed: int = 0,
              max_strides: int = 200, sim: SimParams | None = None
              ) -> tuple[MarkerTable, dict]:
    """A table for ``robot`` (default: the nominal one) from its calibration walks: one entry
    per (gait, ground) of the mean of ``strides`` steady measured markers. Returns (table,
    cost): cost["strides"] the strides walked in all, ``per_entry`` each entry's, and
    ``no_entry`` the pairs that got none. ``grounds``: name -> segment fields
    (``grounds.GROUNDS`` style); ``gaits``: library names; ``robot``: a ``RobotParams`` or a
    mapping of the fields that differ from the nominal robot; ``sensor``: the env's sensor
    model (None: perfect encoders).

    >>> import gymnasium as gym
    >>> from rhex_gym import RobotParams
    >>> from rhex_gym.bridge.calibration import calibrate
    >>> from rhex_gym.world.grounds import GROUNDS
    >>> from wrappers import MarkerTable, TerrainLabelObservation
    >>> robot = RobotParams(body_mass=3.0)
    >>> grounds = {name: GROUNDS[name] for name in ("k30000", "sand")}
    >>> table, cost = calibrate(grounds, ["slow"], robot, strides=2, sensor="default")
    >>> sorted(e.name for e in table.entries), cost["no_entry"]
    (['k30000', 'sand'], [])
    >>> env = TerrainLabelObservation(gym.make("rhex_gym:BipedRHex-v2", track="mixed",
    ...                                        robot=robot, sensor="default"), table=table)

    Saved with ``table.save("mine.npz")``, it loads with ``MarkerTable.load("mine.npz")`` or
    goes to the wrapper as ``table="mine.npz"``, which checks it against the env's robot.
    """
    robot = calibration_robot(robot)
    if strides < 1 or max_strides < strides + 4:
        raise ValueError(f"calibrate: strides must be >= 1 and max_strides >= strides + 4, got "
                         f"{strides} and {max_strides}")
    robot, sim = robot or RobotParams(), sim or SimParams()
    meta = table_metadata(robot, sim, k)
    names = list(grounds)
    table = MarkerTable(k, meta)
    cost: dict[str, Any] = {"strides": 0, "per_entry": {}, "no_entry": []}
    for gait in gaits:
        for name in names:
            samples, walked = calibration_entry(gait, grounds[name], robot, strides, sensor, k,
                                                seed, max_strides, sim)
            cost["strides"] += walked
            cost["per_entry"][f"{gait} on {name}"] = walked
            if samples is None:
                cost["no_entry"].append(f"{gait} on {name}")
                continue
            table.add(TableEntry(samples.mean(axis=0), tuple(resolve_gait(gait).as_array()
                                                                .astype(float)),
                                 terrain_id(name, names), name,
                                 float(grounds[name]["stiffness"]), samples))
    table.metadata.update({"gaits": list(gaits), "grounds": grounds, "box_gaits": 0,
                           "no_entry": cost["no_entry"], "aperiodic": [],
                           "calibration": {"strides_per_entry": strides,
                                           "strides_walked": cost["strides"],
                                           "sensor": _sensor_meta(sensor), "seed": seed}})
    return table, cost


def covering_table(grounds: dict[str, dict], gaits: list[str], robots: list[RobotParams],
                   strides: int = 8, sensor: Any = None, k: int = DEFAULT_K, seed: int = 0,
                   max_strides: int = 200, sim: SimParams | None = None,
                   nominal: RobotParams | None = None) -> tuple[MarkerTable, dict]:
    """One table for a range of robots: the entries of ``calibrate`` for each of ``robots``
    (walked with ``seed``), all in one table under the same terrain ids, so that a stride
    matches the nearest robot's entry of its ground. The table is made for ``nominal``
    (default: the nominal robot; the wrapper checks a file against the env's ``robot``) and
    lists the robots in ``metadata["calibration"]["robots"]``. Returns (table, cost) as
    ``calibrate``, with ``cost["strides"]`` summed over the robots. Its nearest two entries
    are often one ground's for two robots, so the label's margin and the unknown-ground test
    (both from the two nearest entries) say little with it; and within the default range it
    labels worse than the nominal table (``docs/robots_and_sensors.md``)."""
    if not robots:
        raise ValueError("covering_table: need at least one robot, got an empty list")
    nominal, sim = nominal or RobotParams(), sim or SimParams()
    table = MarkerTable(k, table_metadata(nominal, sim, k))
    cost: dict[str, Any] = {"strides": 0, "per_robot": [], "no_entry": []}
    for i, robot in enumerate(robots):
        part, c = calibrate(grounds, gaits, robot, strides, sensor, k, seed, max_strides, sim)
        for entry in part.entries:
            table.add(entry)
        cost["strides"] += c["strides"]
        cost["per_robot"].append(c["strides"])
        cost["no_entry"] += [f"robot {i}: {pair}" for pair in c["no_entry"]]
    table.metadata.update({"gaits": list(gaits), "grounds": grounds, "box_gaits": 0,
                           "no_entry": cost["no_entry"], "aperiodic": [],
                           "calibration": {"strides_per_entry": strides,
                                           "strides_walked": cost["strides"],
                                           "sensor": _sensor_meta(sensor), "seed": seed,
                                           "robots": [dataclasses.asdict(r) for r in robots]}})
    return table, cost


def _sensor_meta(sensor: Any) -> dict | None:
    from ..world.sensors import check_sensor

    model = check_sensor(sensor)
    return None if model is None else dataclasses.asdict(model)
