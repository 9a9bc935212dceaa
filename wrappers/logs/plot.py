"""``rhex-logs classify --plot``: what a person needs to judge a log's labels.

Top: each stride's label over time, one row per ground, against the log's own ground (its
label column or folder) where it has one; strides drawn dark when steady, faint in
proportion to their weight otherwise. Bottom (tables of ``rhex-logs build``): the marker of
the log's steadiest stride against its label's table entry, channel by channel (at most
four), in the channels' units.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .io import JointLog, LogError
from .log_table import LogTable
from .strides import log_strides

MAX_CHANNELS_SHOWN = 4
MIN_RUN = 3  # strides of one label that make a ground the log crossed (cli's segments)


def plotting():
    """matplotlib's pyplot on the Agg backend, or a LogError that says how to install it."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise LogError('--plot needs matplotlib: pip install "rhex_gym[plot]"') from None
    return plt


def plot_log(log: JointLog, result: dict, out: Path, table: LogTable | None = None) -> None:
    plt = plotting()
    labels, starts = result["labels"], result["starts"]
    truth = result.get("truth") or []
    grounds = sorted({g for g in [*labels, *truth] if g}, key=lambda g: (
        table.labels.index(g) if table is not None and g in table.labels else 1 << 30, g))
    row = {g: i for i, g in enumerate(grounds)}
    weights = result.get("weights") or [1.0 if s else 0.3 for s in result["steady"]]
    fig, axes = plt.subplots(2 if table is not None else 1, 1, squeeze=False,
                             figsize=(9, 5.6 if table is not None else 3.4))
    ax = axes[0, 0]
    for i, lab in enumerate(labels):
        a, b = starts[i], starts[i + 1]
        if i < len(truth) and truth[i]:
            ax.plot([a, b], [row[truth[i]]] * 2, color="0.75", lw=7, solid_capstyle="butt",
                    label="truth" if i == 0 else None)
        if lab:
            steady = result["steady"][i]
            ax.plot([a, b], [row[lab]] * 2, color="C0" if steady else "C1", lw=3,
                    alpha=1.0 if steady else 0.25 + 0.75 * float(weights[i]),
                    solid_capstyle="butt")
    ax.set_yticks(range(len(grounds)), grounds, fontsize=7)
    ax.set_ylim(-0.7, len(grounds) - 0.3)
    ax.set_xlabel("t [s]")
    runs = {sg["ground"] for sg in result.get("segments", []) if sg["ground"] and
            sg["strides"] >= MIN_RUN}
    named = f"{len(runs)} grounds" if len(runs) > 1 else (result["log_label"] or "-")
    ax.set_title(f"{Path(log.source).name}: {named} (blue: steady strides, orange: not steady, "
                 "faint as their weight; grey: the log's own ground)", fontsize=9)
    if table is not None and labels:
        plot_marker(axes[1, 0], log, result, table, weights)
    fig.tight_layout()
    tmp = out.with_name(f".{out.stem}.partial{out.suffix}")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(out)


def plot_marker(ax, log: JointLog, result: dict, table: LogTable, weights) -> None:
    """The steadiest stride's marker against its label's entry."""
    st = log_strides(log, table.k, result["period"], table.derivatives, table.align_channel)
    i = int(np.argmax(weights))
    lab = result["labels"][i]
    entry = table.markers[table.labels.index(lab)] * table.scale
    phase = (np.arange(table.k) + 0.5) / table.k
    for c in range(min(MAX_CHANNELS_SHOWN, st.markers.shape[2])):
        n = len(table.names)
        name = table.names[c] if c < n else f"d/dt {table.names[c - n]}"
        ax.plot(phase, st.markers[i, :, c], color=f"C{c}", lw=1.5, label=f"{name}: stride {i}")
        ax.plot(phase, entry[:, c], color=f"C{c}", lw=1.0, ls="--", label=f"{name}: {lab}")
    ax.set_xlabel("phase within the stride [cycles]")
    ax.set_ylabel("marker [channel units]")
    ax.set_title(f"stride {i} (the steadiest) against the table entry of {lab!r}", fontsize=9)
    ax.legend(fontsize=6, ncol=2, loc="best")
