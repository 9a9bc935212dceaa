"""Build a marker lookup table by simulation (paper Section IV-A).

    python experiments/build_marker_table.py --stiffness 30000 15000 10000 8000 5000 \\
        --out FILE.npz [--grounds sand mud ...] [--gaits default slow ...] [--k 100]
        [--strides 16] [--plot FILE.png] [--jobs N] [--seed 0]

For every (gait, ground): walk steady on near-rigid ground, switch to the target ground (a
stiffness, or a named ground of rhex_gym/world/grounds.py), wait for steady state (d below the
threshold on three strides running), then average ``--strides`` steady markers. One entry per
(gait, ground), terrain ids shared across gaits; a gait that bogs down or falls on a ground has
no entry there (listed in the metadata). Runs in parallel over cores with a progress bar;
writes the table atomically. The logic is ``rhex_gym.bridge.marker_tables`` (also
``rhex-gym build-table``); this script adds the figure.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from rhex_gym.bridge.cli import add_build_table_args, run_build_table  # noqa: E402
from rhex_gym.results_io import pyplot, save_figure  # noqa: E402
from rhex_gym.world.gaits import GAIT_LIBRARY  # noqa: E402
from wrappers.core.table import MarkerTable  # noqa: E402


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
    add_build_table_args(p)
    p.add_argument("--plot", type=Path, default=None,
                   help="write a Fig. 5 style figure of the markers of gait default (else the "
                        "first of --gaits) here (.png)")
    p.add_argument("--seed", type=int, default=0, help="unused: the build is deterministic")
    a = p.parse_args(argv)
    table = run_build_table(p, a)
    if a.plot:
        plot_table(table, a.plot, a.gaits[0] if "default" not in a.gaits else "default")
        print(f"wrote {a.plot}")
    return table


if __name__ == "__main__":
    main()
