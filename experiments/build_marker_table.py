"""Build a marker lookup table by simulation (paper Section IV-A).

    python experiments/build_marker_table.py --stiffness 30000 15000 10000 8000 5000 \\
        --out FILE.npz [--grounds sand mud ...] [--gaits default slow ...] [--k 100]
        [--strides 16] [--plot FILE.png] [--jobs N] [--seed 0]

For every (gait, ground): walk steady on near-rigid ground, switch to the target ground (a
stiffness, or a named ground of rhex_gym/grounds.py), wait for steady state (d below the
threshold on three strides running), then average ``--strides`` steady markers. One entry per
(gait, ground), terrain ids shared across gaits; a gait that bogs down or falls on a ground has
no entry there (listed in the metadata). Runs in parallel over cores with a progress bar;
writes the table atomically.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from experiments._common import pyplot, save_figure  # noqa: E402
from rhex_gym.gaits import GAIT_LIBRARY  # noqa: E402
from rhex_gym.grounds import GROUNDS  # noqa: E402
from rhex_gym.params import RobotParams, SimParams  # noqa: E402
from rhex_gym.sim import BipedSim  # noqa: E402
from rhex_gym.track import RIGID_DAMPING, RIGID_STIFFNESS, Track  # noqa: E402
from wrappers.markers import DEFAULT_K, stride_marker  # noqa: E402
from wrappers.poincare import DEFAULT_BASE_THRESHOLD, SteadyDetector  # noqa: E402
from wrappers.table import MarkerTable, TableEntry  # noqa: E402

RIGID_RUN = 3.0  # [m] of near-rigid ground before the switch
MAX_STRIDES = 200


def table_metadata(robot: RobotParams, sim: SimParams, k: int,
                   threshold: float = DEFAULT_BASE_THRESHOLD) -> dict:
    """What a table depends on; ``MarkerTable.load(expect=...)`` compares it."""
    return {"robot": dataclasses.asdict(robot), "sim": dataclasses.asdict(sim), "k": k,
            "threshold": threshold}


def build_entry(gait_name: str, ground: dict, k: int = DEFAULT_K, n_steady: int = 16,
                robot: RobotParams | None = None, sim: SimParams | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """(mean marker (k, 4), steady markers (n_steady, k, 4)) of one gait on one ground
    (``ground``: segment properties without the length)."""
    robot, sim_params = robot or RobotParams(), sim or SimParams()
    gait = GAIT_LIBRARY[gait_name]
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
    stack = np.array(recent)
    raise Aperiodic(stack.mean(axis=0), stack)


class GaitFailed(RuntimeError):
    """The gait falls or diverges on this ground: it has no steady marker there."""


class Aperiodic(Exception):  # noqa: N818 - an outcome, not an error
    """No period-1 steady state; carries the mean marker of the last strides."""

    def __init__(self, mean: np.ndarray, samples: np.ndarray):
        super().__init__("no period-1 steady state")
        self.mean, self.samples = mean, samples


def _job(args):
    gait, name, ground, k, n_steady = args
    try:
        return args, build_entry(gait, ground, k, n_steady)
    except GaitFailed:
        return args, None
    except Aperiodic as a:
        return args, (a.mean, a.samples, "aperiodic")


def build_table(gaits: list[str], grounds: dict[str, dict], k: int = DEFAULT_K,
                n_steady: int = 16, jobs: int | None = None, progress: bool = True
                ) -> MarkerTable:
    """``grounds``: name -> segment properties (``rhex_gym.grounds.GROUNDS`` style)."""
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
    failed = [f"{t[0]} on {t[1]}" for t in tasks if results[t[0], t[1]] is None]
    aperiodic = [f"{t[0]} on {t[1]}" for t in tasks
                 if results[t[0], t[1]] is not None and len(results[t[0], t[1]]) == 3]
    meta.update({"gaits": gaits, "grounds": grounds, "no_entry": failed,
                 "aperiodic": aperiodic})
    table = MarkerTable(k, meta)
    for t in tasks:
        if results[t[0], t[1]] is None:
            continue
        g, name, props = t[0], t[1], t[2]
        mean, samples = results[g, name][:2]
        table.add(TableEntry(mean, tuple(GAIT_LIBRARY[g].as_array().astype(float)),
                             names.index(name), name, float(props["stiffness"]), samples))
    return table


def plot_table(table: MarkerTable, path: Path, gait: str = "default") -> None:
    """Fig. 5 style: angle and speed error markers of one gait, one line per ground."""
    plt = pyplot()

    key = tuple(GAIT_LIBRARY[gait].as_array().astype(float))
    idx = table.entries_for(key)
    fig, axes = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    phase = (np.arange(table.k) + 0.5) / table.k
    cmap = plt.get_cmap("viridis")
    for n, i in enumerate(idx):
        e = table.entries[i]
        c = cmap(n / max(1, len(idx) - 1))
        axes[0].plot(phase, e.marker[:, 0], color=c, label=e.name)
        axes[1].plot(phase, e.marker[:, 2], color=c)
    axes[0].set_ylabel("hip angle error, leg 1 [rad]")
    axes[1].set_ylabel("hip speed error, leg 1 [rad/s]")
    axes[1].set_xlabel("stride phase")
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"Marker lookup table, gait '{gait}' (cf. paper Fig. 5)")
    save_figure(fig, path)


def main(argv: list[str] | None = None) -> MarkerTable:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--stiffness", type=float, nargs="*", default=[], help="k_g values [N/m]")
    p.add_argument("--grounds", nargs="*", default=[], choices=list(GROUNDS),
                   help="named grounds of rhex_gym/grounds.py")
    p.add_argument("--out", type=Path, required=True, help="write the table here (.npz)")
    p.add_argument("--gaits", nargs="+", default=list(GAIT_LIBRARY), choices=list(GAIT_LIBRARY),
                   help="gaits to build entries for (names from rhex_gym/gaits.py)")
    p.add_argument("--k", type=int, default=DEFAULT_K, help="marker samples per stride")
    p.add_argument("--strides", type=int, default=16, help="steady markers averaged per entry")
    p.add_argument("--jobs", type=int, default=None, help="worker processes (None: one per core)")
    p.add_argument("--plot", type=Path, default=None,
                   help="write a Fig. 5 style figure of the markers of gait default (else the "
                        "first of --gaits) here (.png)")
    p.add_argument("--seed", type=int, default=0, help="unused: the build is deterministic")
    a = p.parse_args(argv)
    bad = [s for s in a.stiffness if not (math.isfinite(s) and s > 0)]
    if bad:
        p.error(f"--stiffness values must be positive numbers, got {bad}")
    if a.k < 1 or a.strides < 1:
        p.error(f"--k and --strides must be >= 1, got {a.k}, {a.strides}")
    if not a.stiffness and not a.grounds:
        p.error("give --stiffness values and/or --grounds names")
    grounds = {f"k{s:g}": {"stiffness": s} for s in a.stiffness}
    grounds.update({name: GROUNDS[name] for name in a.grounds})
    table = build_table(a.gaits, grounds, a.k, a.strides, a.jobs)
    table.save(a.out)
    print(f"wrote {a.out}: {table}")
    if table.metadata["no_entry"]:
        print("no entry (falls or diverges): " + ", ".join(table.metadata["no_entry"]))
    if table.metadata["aperiodic"]:
        print("no period-1 steady state (entry = mean of the last strides): "
              + ", ".join(table.metadata["aperiodic"]))
    if a.plot:
        plot_table(table, a.plot, a.gaits[0] if "default" not in a.gaits else "default")
        print(f"wrote {a.plot}")
    return table


if __name__ == "__main__":
    main()
