"""Out-of-table detection in static mode (issue 16): the three figures of the issue.

    python experiments/studies/unknown_ground.py [--tracks 20] [--seed 0] [--noise SIGMA ...]
        [--table FILE] [--segment-length 10] [--json results/unknown_ground.json]

Walks with the default gait (each track once) and classifies every stride with
``TerrainClassifier(table, unknown=True)`` (``wrappers.core.coverage``), once per ``--noise``
level (hip-encoder noise added to the recorded traces, ``wrappers.core.markers.add_sensor_noise``):

1. a track of 100000, 3000 and 30000 N/m (``--segment-length`` m each): the share of the
   first two grounds' steady strides labelled "unknown" (target >= 90%);
2. paper Table I: the share of steady strides labelled right (target 100%, none unknown);
3. ``--tracks`` random Table I-valued tracks (``random-table1``, seeds seed .. seed+N-1):
   the share of steady strides wrongly "unknown" (target <= 1%).

Also, for information, the shipped track ``off_table`` (grounds between the Table I values,
which the stiffness estimate interpolates): the share of its steady strides called unknown.

A stride's truth is the ground under the body at the end of the stride (as in
``benchmark_classifier.py``).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import numpy as np  # noqa: E402

from experiments.benchmark_classifier import DEFAULT_TABLE, walk  # noqa: E402
from rhex_gym.results_io import machine, repo_relative, write_json_atomic  # noqa: E402
from rhex_gym.world.track import Segment, Track, random_track, resolve_track  # noqa: E402
from wrappers.core.classifier import UNKNOWN, TerrainClassifier  # noqa: E402
from wrappers.core.markers import add_sensor_noise  # noqa: E402
from wrappers.core.table import MarkerTable  # noqa: E402

OFF_TABLE = (100000.0, 3000.0, 30000.0)  # [N/m], the track
BETWEEN = Path(__file__).resolve().parents[2] / "rhex_gym" / "world" / "tracks" / "off_table.toml"


def classify(walked: dict, table: MarkerTable, seed: int, noise: float) -> dict:
    """Label the strides of one walk (``benchmark_classifier.walk``) seen through sensor noise
    ``noise`` [rad] (drawn from ``seed``); per stride the truth [N/m], the steady flag, the
    label's stiffness [N/m] (nan for unknown), the unknown and extrapolated flags."""
    rng = np.random.default_rng(seed)
    clf = TerrainClassifier(table, unknown=True)
    name2k = {e.terrain_id: e.stiffness for e in table.entries}
    out = {"truth": walked["truth"], "fell": walked["fell"]}
    labs = [clf.update(add_sensor_noise(tr, noise, rng) if noise > 0 else tr)
            for tr in walked["traces"]]
    out["steady"] = np.array([h.steady for h in labs])
    out["unknown"] = np.array([h.stride_label == UNKNOWN for h in labs])
    out["label_k"] = np.array([name2k.get(h.stride_label, math.nan) for h in labs])
    out["extrapolated"] = np.array([h.extrapolated for h in labs])
    out["estimate"] = np.array([h.estimate for h in labs])
    out["table_distance"] = np.array([h.table_distance for h in labs])
    out["limit"] = np.array([h.unknown_limit for h in labs])
    return out


def per_ground(run: dict) -> list[dict]:
    """Steady-stride figures per true ground [N/m]."""
    rows = []
    for k in dict.fromkeys(run["truth"].tolist()):
        s = run["steady"] & (run["truth"] == k)
        rows.append({"stiffness": k, "n_steady": int(s.sum()),
                     "unknown": float(run["unknown"][s].mean()) if s.any() else math.nan,
                     "right": float((run["label_k"][s] == k).mean()) if s.any() else math.nan,
                     "extrapolated": float(run["extrapolated"][s].mean()) if s.any()
                     else math.nan,
                     "median_estimate": float(np.median(run["estimate"][s])) if s.any()
                     else math.nan,
                     "median_table_distance": float(np.median(run["table_distance"][s]))
                     if s.any() else math.nan,
                     "median_limit": float(np.median(run["limit"][s])) if s.any()
                     else math.nan})
    return rows


def figures_at(noise: float, walks: dict, table: MarkerTable, seed: int) -> dict:
    """The issue's figures (and per-ground rows) at one sensor noise level [rad]."""
    off = classify(walks["off"], table, seed, noise)
    first_two = off["steady"] & np.isin(off["truth"], OFF_TABLE[:2])
    t1 = classify(walks["table1"], table, seed, noise)
    between = classify(walks["between"], table, seed, noise)
    runs = [classify(w, table, seed + n, noise) for n, w in enumerate(walks["random"])]
    r_steady = np.concatenate([r["steady"] for r in runs])
    r_unknown = np.concatenate([r["unknown"] for r in runs])[r_steady]
    r_right = np.concatenate([r["label_k"] == r["truth"] for r in runs])[r_steady]
    figures = {
        "off_table_first_two_unknown": float(off["unknown"][first_two].mean()),
        "off_table_n_steady": int(first_two.sum()),
        "table1_steady_right": float((t1["label_k"] == t1["truth"])[t1["steady"]].mean()),
        "table1_steady_unknown": int(t1["unknown"][t1["steady"]].sum()),
        "table1_wrongly_unknown": float(t1["unknown"][t1["steady"]].mean()),
        "random_wrongly_unknown": float(r_unknown.mean()),
        "random_steady_right": float(r_right.mean()),
        "random_n_steady": int(r_steady.sum()),
        "between_entries_unknown": float(between["unknown"][between["steady"]].mean()),
    }
    targets = {"off_table_first_two_unknown": figures["off_table_first_two_unknown"] >= 0.9,
               "table1_steady_right": figures["table1_steady_right"] == 1.0,
               "random_wrongly_unknown": figures["random_wrongly_unknown"] <= 0.01}
    return {"noise": noise, "figures": figures, "targets_met": targets,
            "off_table": per_ground(off), "table1": per_ground(t1),
            "between_entries": per_ground(between)}


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--tracks", type=int, default=20,
                   help="random Table I-valued tracks to walk (figure 3)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the resets, the random tracks (track n: seed + n) and the noise")
    p.add_argument("--noise", type=float, nargs="+", default=[0.0], metavar="SIGMA",
                   help="hip-angle sensor noise levels [rad] (wrappers.core.markers."
                        "add_sensor_noise); every track is walked once and classified at each")
    p.add_argument("--table", type=Path, default=DEFAULT_TABLE, help="marker table (.npz)")
    p.add_argument("--segment-length", type=float, default=10.0,
                   help="length of each ground of the off-table track [m]")
    p.add_argument("--json", type=Path, default=Path("results/unknown_ground.json"),
                   help="where to write the figures (JSON, written atomically)")
    a = p.parse_args(argv)
    if a.tracks < 1:
        p.error(f"--tracks must be >= 1, got {a.tracks}")
    for sigma in a.noise:
        if not (math.isfinite(sigma) and sigma >= 0):
            p.error(f"--noise must be finite numbers >= 0 [rad], got {sigma}")
    if not (math.isfinite(a.segment_length) and a.segment_length > 0):
        p.error(f"--segment-length must be a positive number [m], got {a.segment_length}")
    table = MarkerTable.load(a.table)

    walks = {"off": walk(Track([Segment(a.segment_length, k) for k in OFF_TABLE]), a.seed),
             "table1": walk(resolve_track("table1"), a.seed),
             "between": walk(resolve_track(str(BETWEEN)), a.seed),
             "random": [walk(random_track(np.random.default_rng(a.seed + n)), a.seed + n)
                        for n in range(a.tracks)]}
    fell = bool(walks["off"]["fell"] or walks["table1"]["fell"] or walks["between"]["fell"]
                or any(w["fell"] for w in walks["random"]))
    by_noise = [figures_at(sigma, walks, table, a.seed) for sigma in a.noise]
    out = {"by_noise": by_noise, "fell": fell,
           "config": {k: (repo_relative(v) if isinstance(v, Path) else v)
                      for k, v in vars(a).items()},
           "machine": machine()}
    for res in by_noise:
        f = res["figures"]
        print(f"--- sensor noise {res['noise']:g} rad")
        print(f"off-table track ({', '.join(f'{k:g}' for k in OFF_TABLE)} N/m): first two "
              f"grounds unknown on {100 * f['off_table_first_two_unknown']:.1f}% of "
              f"{f['off_table_n_steady']} steady strides (target >= 90%)")
        for row in res["off_table"]:
            print(f"  {row['stiffness']:>8g} N/m: {row['n_steady']:>3} steady, unknown "
                  f"{100 * row['unknown']:.0f}%, right {100 * row['right']:.0f}%, extrapolated "
                  f"{100 * row['extrapolated']:.0f}%, table distance "
                  f"{row['median_table_distance']:.2f} (limit {row['median_limit']:.2f})")
        print(f"Table I: {100 * f['table1_steady_right']:.1f}% of steady strides right, "
              f"{f['table1_steady_unknown']} unknown (target 100%)")
        print(f"{a.tracks} random Table I tracks: {100 * f['random_wrongly_unknown']:.2f}% of "
              f"{f['random_n_steady']} steady strides wrongly unknown (target <= 1%); "
              f"{100 * f['random_steady_right']:.1f}% right")
        print(f"between-entries track (off_table): {100 * f['between_entries_unknown']:.1f}% "
              "of steady strides unknown (inside the table's chain: ideally 0)")
    print("noise [rad] | off-table unknown | Table I wrongly unknown | random wrongly unknown")
    for res in by_noise:
        f = res["figures"]
        print(f"{res['noise']:>11g} | {100 * f['off_table_first_two_unknown']:>16.1f}% | "
              f"{100 * f['table1_wrongly_unknown']:>22.1f}% | "
              f"{100 * f['random_wrongly_unknown']:>21.2f}%")
    write_json_atomic(a.json, out)
    print(f"wrote {a.json}")
    return out


if __name__ == "__main__":
    main()
