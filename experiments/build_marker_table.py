"""Build a marker lookup table by simulation (paper Section IV-A).

    python experiments/build_marker_table.py --stiffness 30000 15000 10000 8000 5000 \\
        --out FILE.npz [--gaits default slow ...] [--k 100] [--strides 16] [--plot FILE.png]
        [--jobs N] [--seed 0]

For every (gait, stiffness): walk steady on near-rigid ground, switch to the target
stiffness, wait for steady state (d below the threshold on three strides running), then
average ``--strides`` steady markers. One entry per (gait, ground), terrain ids shared across
gaits. Runs in parallel over cores with a progress bar; writes the table atomically.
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

from rhex_gym.gaits import GAIT_LIBRARY  # noqa: E402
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


def build_entry(gait_name: str, stiffness: float, damping: float = 100.0,
                friction: float | None = None, k: int = DEFAULT_K, n_steady: int = 16,
                robot: RobotParams | None = None, sim: SimParams | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """(mean marker (k, 4), steady markers (n_steady, k, 4)) of one gait on one ground."""
    robot, sim_params = robot or RobotParams(), sim or SimParams()
    gait = GAIT_LIBRARY[gait_name]
    target = {"length": 1000.0, "stiffness": stiffness, "damping": damping}
    if friction is not None:
        target["friction"] = friction
    track = Track([{"length": RIGID_RUN, "stiffness": RIGID_STIFFNESS,
                    "damping": RIGID_DAMPING}, target])
    s = BipedSim(robot, sim_params, track, gait)
    detector = SteadyDetector()
    steady_run, markers = 0, []
    for _ in range(MAX_STRIDES):
        rec = s.run_stride(gait)
        if rec.log.fell or rec.log.diverged:
            raise RuntimeError(f"gait {gait_name!r} fell on k_g = {stiffness} N/m while "
                               "building its marker")
        trace = s.stride_trace(rec)
        st = detector.update(trace)
        on_target = rec.x_start > RIGID_RUN + robot.leg_rest_length
        steady_run = steady_run + 1 if (st.steady and on_target) else 0
        if steady_run > 3:
            markers.append(stride_marker(trace, k))
            if len(markers) == n_steady:
                stack = np.array(markers)
                return stack.mean(axis=0), stack
    raise RuntimeError(f"gait {gait_name!r} on k_g = {stiffness} N/m did not reach steady "
                       f"state within {MAX_STRIDES} strides")


def _job(args):
    return args, build_entry(*args)


def build_table(gaits: list[str], stiffnesses: list[float], k: int = DEFAULT_K,
                n_steady: int = 16, jobs: int | None = None, progress: bool = True
                ) -> MarkerTable:
    jobs = jobs or os.cpu_count() or 1
    tasks = [(g, float(s), 100.0, None, k, n_steady) for g in gaits for s in stiffnesses]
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
                results[args] = res
                if bar:
                    bar.update()
    else:
        for t in tasks:
            results[t] = build_entry(*t)
            if bar:
                bar.update()
    if bar:
        bar.close()
    meta = table_metadata(RobotParams(), SimParams(), k)
    meta.update({"gaits": gaits, "stiffness": stiffnesses})
    table = MarkerTable(k, meta)
    for t in tasks:
        g, s = t[0], t[1]
        mean, samples = results[t]
        table.add(TableEntry(mean, tuple(GAIT_LIBRARY[g].as_array().astype(float)),
                             stiffnesses.index(s), f"k={s:g}", s, samples))
    return table


def plot_table(table: MarkerTable, path: Path, gait: str = "default") -> None:
    """Fig. 5 style: angle and speed error markers of one gait, one line per ground."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> MarkerTable:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--stiffness", type=float, nargs="+", required=True, help="k_g values [N/m]")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--gaits", nargs="+", default=list(GAIT_LIBRARY), choices=list(GAIT_LIBRARY))
    p.add_argument("--k", type=int, default=DEFAULT_K, help="marker samples per stride")
    p.add_argument("--strides", type=int, default=16, help="steady markers averaged per entry")
    p.add_argument("--jobs", type=int, default=None, help="worker processes (default: cores)")
    p.add_argument("--plot", type=Path, default=None)
    p.add_argument("--seed", type=int, default=0, help="unused: the build is deterministic")
    a = p.parse_args(argv)
    bad = [s for s in a.stiffness if not (math.isfinite(s) and s > 0)]
    if bad:
        p.error(f"--stiffness values must be positive numbers, got {bad}")
    if a.k < 1 or a.strides < 1:
        p.error(f"--k and --strides must be >= 1, got {a.k}, {a.strides}")
    table = build_table(a.gaits, a.stiffness, a.k, a.strides, a.jobs)
    table.save(a.out)
    print(f"wrote {a.out}: {table}")
    if a.plot:
        plot_table(table, a.plot, a.gaits[0] if "default" not in a.gaits else "default")
        print(f"wrote {a.plot}")
    return table


if __name__ == "__main__":
    main()
