"""Table entries for a clock the table lacks, simulated by the env (issue 16, any gait).

The paper's table (Section IV-A) holds one steady marker per (gait, ground), made by
experiment; a continuous-action policy plays clocks no table holds. Interpolating the
table between clocks does not work: the marker moves by more than the distance between two
Table I grounds when the duty changes by 0.005 or the stance offset by 0.02 rad (touchdown
and the clock's phase switch move across the marker's bins), and a model of the marker over
the box from 256 clocks labels only half of the held-out strides right
(``experiments/studies/gait_model_study.py``). So the table is completed the paper's way, by
experiment: for a clock without entries, the env simulates that clock on each of the
table's grounds with the env's robot and simulation parameters (``marker_simulation``:
``rhex_gym.bridge.marker_tables.simulate_marker``, the same procedure that built the table) and the
entries join the table. The env itself knows nothing of markers.

It happens on the clock's first steady stride (only a steady stride gets a label) that
follows a stride of the same clock (Eq. 3 then compared two samples of that clock's return
map), so a stochastic policy whose clock changes every stride never pays for it (nor gets
a label: strides on no clock's cycle are not labelled). It costs about 0.02 s per ground
(``experiments/studies/continuous_clocks.py``), once per clock and wrapper (each wrapper loads its
own table; the vector wrapper's sub-envs share one).
"""

from __future__ import annotations

import functools
import math
import time
import warnings

from wrappers.core.table import MarkerTable, TableEntry


class ClockEntries:
    """``__call__(gait_key)`` -> the new entries of that clock, one per ground of ``table``
    on which the clock neither falls nor stalls; [] for a clock it has done before.
    ``simulate(gait, ground, k, n_steady)`` gives (mean marker, steady markers) or None
    (``marker_simulation``); the grounds are
    the table's ``metadata["grounds"]`` (name -> segment properties, written by ``rhex-gym
    build-table``). ``clocks`` and ``seconds`` count the work done."""

    def __init__(self, simulate, table: MarkerTable, n_steady: int = 16):
        grounds = table.metadata.get("grounds")
        if not isinstance(grounds, dict) or not grounds:
            raise ValueError("ClockEntries: the table's metadata has no 'grounds' (name -> "
                             "segment properties), so its entries cannot be simulated for "
                             "another clock; build the table with `rhex-gym build-table`")
        self.simulate, self.table, self.n_steady = simulate, table, int(n_steady)
        # the terrain id of each ground, by name, from the table's entries (the metadata's
        # order is not the ids'); a ground with no entry has no label slot and is left out
        self.ids = {e.name: e.terrain_id for e in table.entries}
        self.grounds = {name: props for name, props in grounds.items() if name in self.ids}
        self.done: set[tuple] = set()  # clocks simulated (shared by the classifiers using it)
        self.clocks, self.seconds = 0, 0.0
        self._warned_empty = False

    def __call__(self, gait: tuple[float, float, float, float]) -> list[TableEntry]:
        key = tuple(gait)
        if key in self.done:
            return []
        self.done.add(key)
        start = time.perf_counter()
        out = []
        for name, props in sorted(self.grounds.items()):
            res = self.simulate(gait, props, self.table.k, self.n_steady)
            if res is None:
                continue
            mean, samples = res
            out.append(TableEntry(mean, gait, self.ids[name], name,
                                  float(props.get("stiffness", math.nan)), samples))
        self.clocks += 1
        self.seconds += time.perf_counter() - start
        if not out and not self._warned_empty:
            self._warned_empty = True
            warnings.warn(f"ClockEntries: clock {key} falls, diverges or stalls on every ground "
                          "of the table, so its strides get no label; warned once",
                          RuntimeWarning, stacklevel=3)
        return out


def marker_simulation(base):
    """How to simulate a clock's table entries for the robot of env ``base``: its own
    ``simulate_marker(gait, ground, k, n_steady)`` if it has one; for a rhex_gym env (its
    ``robot`` and ``sim_params``), ``rhex_gym.bridge.marker_tables.simulate_marker`` with them;
    else None. Table building lives with the simulator, so it is imported only here."""
    own = getattr(base, "simulate_marker", None)
    if callable(own):
        return own
    robot, sim = getattr(base, "robot", None), getattr(base, "sim_params", None)
    if robot is None or sim is None:
        return None
    from rhex_gym.bridge.marker_tables import simulate_marker
    from rhex_gym.world.params import RobotParams, SimParams

    if not (isinstance(robot, RobotParams) and isinstance(sim, SimParams)):
        return None
    return functools.partial(simulate_marker, robot=robot, sim=sim)


def clock_entries_for(base, table: MarkerTable, simulate_clocks: bool | None
                      ) -> ClockEntries | None:
    """The wrappers' ``simulate_clocks`` argument: None (default) completes the table when
    the env's robot can be simulated (``marker_simulation``) and the table names its grounds;
    True requires both; False never completes."""
    if simulate_clocks is not None and not isinstance(simulate_clocks, bool):
        raise ValueError(f"simulate_clocks must be None, True or False, got {simulate_clocks!r}")
    if simulate_clocks is False:
        return None
    simulate = marker_simulation(base)
    named = isinstance(table.metadata.get("grounds"), dict) and bool(table.metadata["grounds"])
    if simulate_clocks and simulate is None:
        raise ValueError(f"simulate_clocks=True needs a rhex_gym env (its robot and sim_params) "
                         f"or an env with simulate_marker(gait, ground, k, n_steady); "
                         f"{type(base).__name__} has neither")
    if simulate_clocks and not named:
        raise ValueError("simulate_clocks=True needs a table whose metadata names its grounds "
                         "(built with `rhex-gym build-table`)")
    return ClockEntries(simulate, table) if simulate is not None and named else None
