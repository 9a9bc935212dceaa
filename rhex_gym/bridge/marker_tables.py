"""Marker lookup tables built by simulation (paper Section IV-A).

For every (gait, ground): walk steady on near-rigid ground, switch to the target ground (a
stiffness, or a named ground of ``grounds.py``), wait for steady state (d below the threshold
on three strides running), then average ``n_steady`` steady markers. One entry per (gait,
ground), terrain ids shared across gaits; a gait that falls on a ground has no entry there
(listed in the metadata). ``build_table`` runs over processes with a progress bar. The command
line: ``rhex-gym build-table`` (``cli.py``) or ``experiments/build_marker_table.py``.
"""

from __future__ import annotations

import dataclasses
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from wrappers.core.markers import DEFAULT_K, stride_marker
from wrappers.core.poincare import DEFAULT_BASE_THRESHOLD, SteadyDetector
from wrappers.core.table import MarkerTable, TableEntry

from ..physics.sim import BipedSim
from ..world.gait import GAIT_BOUNDS, Gait
from ..world.gaits import CONTINUOUS_RANGES, GAIT_LIBRARY
from ..world.params import RobotParams, SimParams
from ..world.track import RIGID_DAMPING, RIGID_STIFFNESS, Track

RIGID_RUN = 3.0  # [m] of near-rigid ground before the switch
MAX_STRIDES = 200


def table_metadata(robot: RobotParams, sim: SimParams, k: int,
                   threshold: float = DEFAULT_BASE_THRESHOLD) -> dict:
    """What a table depends on; ``MarkerTable.load(expect=...)`` compares it."""
    return {"robot": dataclasses.asdict(robot), "sim": dataclasses.asdict(sim), "k": k,
            "threshold": threshold}


def build_entry(gait_name: str | Gait, ground: dict, k: int = DEFAULT_K, n_steady: int = 16,
                robot: RobotParams | None = None, sim: SimParams | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """(mean marker (k, 4), steady markers (n_steady, k, 4)) of one gait (a library name or
    any ``Gait``) on one ground (``ground``: segment properties without the length)."""
    robot, sim_params = robot or RobotParams(), sim or SimParams()
    gait = resolve_gait(gait_name)
    track = Track([{"length": RIGID_RUN, "stiffness": RIGID_STIFFNESS,
                   "damping": RIGID_DAMPING}, {"length": 1000.0, **ground}])
    s = BipedSim(robot, sim_params, track, gait)
    detector = SteadyDetector()
    steady_run, markers, recent = 0, [], []
    for _ in range(MAX_STRIDES):
        rec = s.run_stride(gait)
        if rec.log.fell or rec.log.diverged:
            raise GaitFailed(f"gait {gait_name!r} fell or diverged on {ground} while "
                             "building its marker")
        trace = s.stride_trace(rec)
        st = detector.update(trace)
        on_target = rec.x_start > RIGID_RUN + robot.leg_rest_length
        if on_target:
            recent = (recent + [stride_marker(trace, k)])[-n_steady:]
        steady_run = steady_run + 1 if (st.steady and on_target) else 0
        if steady_run > 3:
            markers.append(stride_marker(trace, k))
            if len(markers) == n_steady:
                stack = np.array(markers)
                return stack.mean(axis=0), stack
    # No period-1 steady state (slip and yield make some gaits period-n or irregular): the
    # entry is the mean over the last strides, flagged by the caller.
    if not recent:
        raise GaitFailed(f"gait {gait_name!r} never reached {ground} in {MAX_STRIDES} strides "
                         "(it stalls)")
    stack = np.array(recent)
    raise Aperiodic(stack.mean(axis=0), stack)


def resolve_gait(gait: str | Gait) -> Gait:
    """A library gait by name, or the clock itself."""
    return gait if isinstance(gait, Gait) else GAIT_LIBRARY[gait]


def gait_label(gait: str | Gait) -> str:
    """How a gait is named in a table's metadata: its library name, or its clock."""
    if isinstance(gait, str):
        return gait
    return "clock(" + ", ".join(f"{x:.5f}" for x in gait.as_array().astype(float)) + ")"


def box_gaits(n: int, seed: int = 0) -> list[Gait]:
    """``n`` clocks spread over the continuous action box (``gaits.CONTINUOUS_RANGES``): a
    Latin hypercube (each field's range cut in n equal strata, one clock per stratum, strata
    paired at random), drawn from ``seed``. Rounded to 1e-5 so that the table's gait keys are
    the clocks themselves."""
    if n < 1:
        raise ValueError(f"box_gaits: n must be >= 1, got {n}")
    rng = np.random.default_rng(seed)
    u = (np.array([rng.permutation(n) for _ in CONTINUOUS_RANGES]).T
         + rng.uniform(size=(n, len(CONTINUOUS_RANGES)))) / n
    out = []
    for row in u:
        values = [round(lo + x * (hi - lo), 5)
                  for x, (_, lo, hi, _) in zip(row, CONTINUOUS_RANGES, strict=True)]
        out.append(Gait(*values))
    return out


class GaitFailed(RuntimeError):
    """The gait falls or diverges on this ground: it has no steady marker there."""


class Aperiodic(Exception):  # noqa: N818 - an outcome, not an error
    """No period-1 steady state; carries the mean marker of the last strides."""

    def __init__(self, mean: np.ndarray, samples: np.ndarray):
        super().__init__("no period-1 steady state")
        self.mean, self.samples = mean, samples


def simulate_marker(gait, ground: dict, k: int = DEFAULT_K, n_steady: int = 16,
                    robot: RobotParams | None = None, sim: SimParams | None = None
                    ) -> tuple[np.ndarray, np.ndarray] | None:
    """``build_entry`` for a clock given as (t_c [s], duty, phi_s [rad], phi_0 [rad]): (mean
    marker, steady markers), the mean of the last strides when there is no period-1 steady
    state, or None when the gait falls, diverges or stalls on ``ground``. What the
    terrain-label wrapper runs with the env's robot and sim (``rhex_gym.bridge.clock_entries``). The
    clock is clipped to ``GAIT_BOUNDS`` (a table's gait key is rounded to 1e-5, which can
    step over a bound such as offset pi/2)."""
    values = [min(max(float(x), lo), hi)
              for x, (lo, hi) in zip(gait, GAIT_BOUNDS.values(), strict=True)]
    try:
        return build_entry(Gait(*values), ground, k, n_steady, robot, sim)
    except GaitFailed:
        return None
    except Aperiodic as a:
        return a.mean, a.samples


def _job(args):
    gait, name, ground, k, n_steady = args
    try:
        return args, build_entry(gait, ground, k, n_steady)
    except GaitFailed:
        return args, None
    except Aperiodic as a:
        return args, (a.mean, a.samples, "aperiodic")


def build_table(gaits: list[str | Gait], grounds: dict[str, dict], k: int = DEFAULT_K,
                n_steady: int = 16, jobs: int | None = None, progress: bool = True,
                box: list[Gait] | None = None) -> MarkerTable:
    """``gaits``: library names or clocks; ``grounds``: name -> segment properties
    (``rhex_gym.world.grounds.GROUNDS`` style). ``box``: more clocks (``box_gaits``), whose
    entries sample the map from clock to marker over the continuous box
    (``experiments/studies/gait_marker_model.py``); a box clock without a period-1 steady state on
    a ground gets no entry there (its mean
    marker is no limit cycle's), and is listed under ``aperiodic`` like a library gait."""
    gaits = list(gaits) + list(box or [])
    jobs = jobs or os.cpu_count() or 1
    tasks = [(g, name, props, k, n_steady) for g in gaits for name, props in grounds.items()]
    results = {}
    bar = None
    if progress:
        try:
            from tqdm import tqdm

            bar = tqdm(total=len(tasks), desc="marker table", unit="entry")
        except ImportError:
            bar = None
    if jobs > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            for args, res in pool.map(_job, tasks):
                results[args[0], args[1]] = res
                if bar:
                    bar.update()
    else:
        for t in tasks:
            results[t[0], t[1]] = _job(t)[1]
            if bar:
                bar.update()
    if bar:
        bar.close()
    meta = table_metadata(RobotParams(), SimParams(), k)
    names = list(grounds)
    failed = [f"{gait_label(t[0])} on {t[1]}" for t in tasks if results[t[0], t[1]] is None]
    aperiodic = [f"{gait_label(t[0])} on {t[1]}" for t in tasks
                 if results[t[0], t[1]] is not None and len(results[t[0], t[1]]) == 3]
    n_box = len(box or [])
    meta.update({"gaits": [gait_label(g) for g in gaits[:len(gaits) - n_box]],
                 "box_gaits": n_box, "grounds": grounds, "no_entry": failed,
                 "aperiodic": aperiodic})
    table = MarkerTable(k, meta)
    box_set = set(box or [])
    for t in tasks:
        res = results[t[0], t[1]]
        if res is None or (t[0] in box_set and len(res) == 3):
            continue
        g, name, props = t[0], t[1], t[2]
        mean, samples = res[:2]
        table.add(TableEntry(mean, tuple(resolve_gait(g).as_array().astype(float)),
                             names.index(name), name, float(props["stiffness"]), samples))
    return table
