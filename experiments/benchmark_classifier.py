"""Classify every stride of a walk (paper Section IV-B, Fig. 6; Section V).

    python experiments/benchmark_classifier.py --track table1|random|FILE.toml
        --mode static|dynamic [--matcher template|learned] [--table FILE] [--noise SIGMA]
        [--gait NAME] [--max-period N] [--tracks N] [--seed N] [--json OUT.json]
        [--plot OUT.png]

Walks the track with the default gait, classifies every stride from its proprioceptive trace
(``info["stride"]``) and prints a per-segment table. ``--noise`` adds zero-mean Gaussian noise
of SIGMA rad to every hip-angle reading; speeds are encoder differences and carry the matching
noise (``wrappers.core.markers.add_sensor_noise``). ``--tracks N`` with ``--track random`` walks N
seeded random tracks and prints the summary over all of them. ``--max-period N`` also accepts
limit cycles of period up to N as steady (``wrappers.core.poincare.SteadyDetector``; 1 is the
paper's Eq. 3).

A stride is correct when its label names the true ground under the body at the end of the
stride; in dynamic mode, entries are mapped to grounds by majority, one to one.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import rhex_gym  # noqa: E402,F401
from rhex_gym.results_io import machine, pyplot, repo_relative, save_figure, write_json_atomic  # noqa: E402
from rhex_gym.world.gaits import GAIT_LIBRARY  # noqa: E402
from rhex_gym.world.grounds import ground_name  # noqa: E402
from rhex_gym.world.track import (  # noqa: E402
    random_ground_track,  # noqa: E402
    random_track,
    resolve_track,
)
from wrappers.core.classifier import TerrainClassifier, gap_fill  # noqa: E402
from wrappers.core.markers import add_sensor_noise  # noqa: E402
from wrappers.core.poincare import SteadyDetector  # noqa: E402
from wrappers.core.table import MarkerTable  # noqa: E402

DEFAULT_TABLE = Path(__file__).resolve().parents[1] / "wrappers" / "tables" / "table1.npz"
GROUNDS_TABLE = DEFAULT_TABLE.with_name("grounds.npz")


def walk(track, seed: int, gait: str = "default", max_strides: int = 1000) -> dict:
    """Walk a track once; keep each stride's trace and the truth (for scoring only)."""
    env = gym.make("rhex_gym:BipedRHex-v2", track=track, gaits=[gait],
                   max_episode_steps=max_strides)
    env.reset(seed=seed)
    traces, truth, names, xs, fell = [], [], [], [], False
    track = env.unwrapped.track
    t0 = time.perf_counter()
    while True:
        _, _, term, trunc, info = env.step(0)
        traces.append(info["stride"])
        truth.append(info["terrain"]["stiffness"])
        names.append(ground_name(track.segment_at(info["x"])))
        xs.append(info["x"])
        if term or trunc:
            fell = bool(info["fell"] or info["diverged"])
            break
    return {"traces": traces, "truth": np.array(truth), "names": np.array(names),
            "x": np.array(xs), "track": track, "fell": fell,
            "walk_s": time.perf_counter() - t0}


def _map_dynamic(labels: np.ndarray, truth: np.ndarray) -> dict[int, str]:
    """Entries -> grounds by majority, one to one (greedy on counts)."""
    pairs = Counter((int(lab), str(k)) for lab, k in zip(labels, truth, strict=True)
                    if lab >= 0)
    mapping, used = {}, set()
    for (lab, k), _ in pairs.most_common():
        if lab not in mapping and k not in used:
            mapping[lab] = k
            used.add(k)
    return mapping


def classify(walked: dict, table: MarkerTable | None, mode: str, matcher: str,
             noise: float, seed: int, max_period: int = 1) -> dict:
    rng = np.random.default_rng(seed)
    clf = TerrainClassifier(table if mode == "static" else None, mode=mode, matcher=matcher,
                            k=None if mode == "static" else (table.k if table else None),
                            detector=SteadyDetector(max_period=max_period))
    t0 = time.perf_counter()
    for tr in walked["traces"]:
        clf.update(add_sensor_noise(tr, noise, rng) if noise > 0 else tr)
    clf.finish()
    wall = time.perf_counter() - t0
    hist = clf.history
    labels = np.array([h.stride_label for h in hist])
    held = np.array([h.held_label for h in hist])
    steady = np.array([h.steady for h in hist])
    truth = walked["names"]  # a stride is correct when its label names the true ground
    truth_k = walked["truth"]
    if mode == "static":
        lab2name = {t: clf.table.terrain_name(t) for t in clf.table.terrain_ids}
    else:
        lab2name = _map_dynamic(labels[steady], truth[steady])
    name2k = {e.name: e.stiffness for e in clf.table.entries}
    name2k.update({n: float(k) for n, k in zip(walked["names"], truth_k, strict=True)})
    to_name = np.vectorize(lambda lab: lab2name.get(int(lab), "none"), otypes=[object])
    filled = gap_fill(labels, steady)
    label_n, held_n, filled_n = to_name(labels), to_name(held), to_name(filled)
    to_k = np.vectorize(lambda n: name2k.get(n, math.nan), otypes=[float])
    label_k, held_k, filled_k = to_k(label_n), to_k(held_n), to_k(filled_n)
    correct = label_n == truth
    est = np.array([h.estimate for h in hist])
    ok_est = steady & np.isfinite(est)
    # detection delay: from the first stride on a new segment to its first correct steady label
    delays = []
    for i in range(1, len(truth)):
        if truth[i] != truth[i - 1]:
            j = i
            while j < len(truth) and truth[j] == truth[i] and not (steady[j] and correct[j]):
                j += 1
            if j < len(truth) and truth[j] == truth[i]:
                delays.append(j - i)
    changes = np.flatnonzero(held[1:] != held[:-1]) + 1
    false_switches = int(sum(1 for i in changes if held_n[i] != truth[i]))
    entries = len(clf.table.entries_for(walked["traces"][0]["gait"]))
    summary = {
        "steady_accuracy": float(correct[steady].mean()) if steady.any() else math.nan,
        "accuracy_with_gap_fill": float((filled_n == truth).mean()),
        "causal_accuracy": float((held_n == truth).mean()),
        "n_strides": int(len(truth)),
        "n_steady": int(steady.sum()),
        "mean_detection_delay_strides": float(np.mean(delays)) if delays else math.nan,
        "max_detection_delay_strides": int(max(delays)) if delays else -1,
        "false_switches": false_switches,
        "n_table_entries": int(entries),
        "stiffness_mae_rel": float(np.mean(np.abs(est[ok_est] - truth_k[ok_est])
                                           / truth_k[ok_est])) if ok_est.any() else math.nan,
        "wall_s": walked["walk_s"] + wall,
        "classify_us_per_stride": wall / max(1, len(truth)) * 1e6,
    }
    strides = [{"i": i, "x": float(walked["x"][i]), "true_stiffness": float(truth_k[i]),
                "label_stiffness": float(label_k[i]), "true_ground": str(truth[i]),
                "label_ground": str(label_n[i]), "held_ground": str(held_n[i]),
                "filled_ground": str(filled_n[i]), "steady": bool(steady[i]),
                "d": float(hist[i].d), "estimate": float(est[i]), "held_stiffness":
                float(held_k[i]), "filled_stiffness": float(filled_k[i]),
                "threshold": float(hist[i].threshold)} for i in range(len(truth))]
    return {"summary": summary, "strides": strides}


def segment_table(result: dict, track) -> str:
    rows = ["  seg  ground     strides  steady  correct(steady)  gap-filled  causal  est. k [N/m]"]
    strides = result["strides"]
    for i, seg in enumerate(track.segments):
        s = [r for r in strides if track.segment_index(r["x"]) == i]
        if not s:
            continue
        st = [r for r in s if r["steady"]]
        ok = sum(r["label_ground"] == r["true_ground"] for r in st)
        fill = sum(r["filled_ground"] == r["true_ground"] for r in s)
        causal = sum(r["held_ground"] == r["true_ground"] for r in s)
        est = [r["estimate"] for r in st if math.isfinite(r["estimate"])]
        est_s = f"{np.median(est):>12.0f}" if est else f"{'-':>12}"
        rows.append(f"  {i:>3}  {ground_name(seg):<9}  {len(s):>7}  {len(st):>6}  "
                    f"{ok:>7}/{len(st):<7}  {fill:>5}/{len(s):<4}  {causal:>3}/{len(s):<3}"
                    f"{est_s}")
    return "\n".join(rows)


def print_summary(summary: dict, title: str) -> None:
    s = summary
    print(f"{title}: steady {100 * s['steady_accuracy']:.1f}% correct ({s['n_steady']}/"
          f"{s['n_strides']} steady), with gap fill {100 * s['accuracy_with_gap_fill']:.1f}%, "
          f"causal {100 * s['causal_accuracy']:.1f}%; detection delay mean "
          f"{s['mean_detection_delay_strides']:.2f} (max {s['max_detection_delay_strides']}) "
          f"strides; false switches {s['false_switches']}; {s['n_table_entries']} entries; "
          f"stiffness error {100 * s['stiffness_mae_rel']:.1f}%; {s['wall_s']:.1f} s wall")


def plot_fig6(result: dict, track, path: Path, title: str) -> None:
    plt = pyplot()

    st = result["strides"]
    x = np.array([r["x"] for r in st])
    steady = np.array([r["steady"] for r in st])
    d = np.array([r["d"] for r in st])
    thr = np.array([r["threshold"] for r in st])
    # the label as a ground name, one row per ground (stiffest first): sand, mud and ice get
    # their own rows, not the stiffness their entries share with k30000
    unlabelled = {"", "none"}  # the name of a stride with no label
    known = sorted(({r["true_ground"] for r in st} | {r["label_ground"] for r in st})
                   - unlabelled,
                   key=lambda n: (not n.startswith("k"), -float(n[1:]) if n.startswith("k")
                                  and n[1:].replace(".", "").isdigit() else 0.0, n))
    row = {n: k for k, n in enumerate(known)}
    truth = np.array([row[r["true_ground"]] for r in st], float)
    lab = np.array([row.get(r["label_ground"], np.nan) for r in st], float)
    fig, (ax0, ax1, ax2) = plt.subplots(3, 1, figsize=(9, 6.5), sharex=True,
                                        gridspec_kw={"height_ratios": [3, 0.5, 2]})
    for i, (a, b, seg) in enumerate(zip(track.starts, track.ends, track.segments, strict=True)):
        for ax in (ax0, ax2):
            ax.axvspan(a, b, color="0.85" if i % 2 else "0.93", zorder=0)
        ax0.text((a + b) / 2, 1.02, ground_name(seg), ha="center", fontsize=8,
                 transform=ax0.get_xaxis_transform())
    ax0.step(x, truth, where="post", color="k", lw=1, label="true ground")
    ax0.plot(x[~steady], lab[~steady], "o", ms=3, mfc="none", color="0.5", label="transient")
    right = np.array([r["label_ground"] == r["true_ground"] for r in st])
    ax0.plot(x[steady & right], lab[steady & right], "o", ms=3, color="tab:red",
             label="steady, right ground")
    if np.any(steady & ~right):
        ax0.plot(x[steady & ~right], lab[steady & ~right], "x", ms=5, color="k",
                 label="steady, wrong ground")
    ax0.set_yticks(range(len(known)), known, fontsize=8)
    ax0.set_ylim(len(known) - 0.5, -0.5)
    ax0.set_ylabel("label (ground)")
    ax0.legend(fontsize=8, loc="lower right")
    fig.suptitle(title, fontsize=10)
    ok = np.array([r["filled_ground"] == r["true_ground"] for r in st])
    ax1.scatter(x, np.zeros_like(x), c=np.where(steady, "tab:red", "tab:blue"),
                marker="s", s=12, alpha=np.where(ok, 1.0, 0.25))
    ax1.set_yticks([])
    ax1.set_ylabel("decision", fontsize=8)
    ax2.semilogy(x, np.maximum(d, 1e-16), ".-", ms=3, lw=0.6)
    ax2.plot(x, thr, "--", color="k", lw=1, label="threshold")
    ax2.set_ylabel("Poincare distance d")
    ax2.set_xlabel("body position x [m]")
    ax2.legend(fontsize=8)
    save_figure(fig, path)


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--track", default="table1",
                   help="table1, mixed, random (Table I grounds), uniform:K or FILE.toml")
    p.add_argument("--mode", choices=["static", "dynamic"], default="static",
                   help="static: match against the marker table (Section IV); dynamic: "
                        "grow the table while walking (Section V)")
    p.add_argument("--matcher", choices=["template", "learned"], default="template",
                   help="template: the paper's Eq. 9; learned: LDA on the entries' markers")
    p.add_argument("--table", type=Path, default=None,
                   help="marker table (.npz; None: the Table I table for --track table1, random or "
                        "FILE.toml, the all-grounds table otherwise)")
    p.add_argument("--gait", default="default", help="library gait to walk with")
    p.add_argument("--noise", type=float, default=0.0, help="hip-angle noise SIGMA [rad]")
    p.add_argument("--max-period", type=int, default=1,
                   help="steady on limit cycles of period <= N (1: the paper's Eq. 3)")
    p.add_argument("--tracks", type=int, default=1, help="random tracks to walk (--track random)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the reset, the random track and the sensor noise (track n: "
                        "seed + n)")
    p.add_argument("--json", type=Path, default=None,
                   help="write the summary and the per-stride results here (JSON)")
    p.add_argument("--plot", type=Path, default=None,
                   help="write the Fig. 6 style figure of the first track here (.png)")
    a = p.parse_args(argv)
    if not (math.isfinite(a.noise) and a.noise >= 0):
        p.error(f"--noise must be a finite number >= 0, got {a.noise}")
    if a.max_period < 1:
        p.error(f"--max-period must be >= 1, got {a.max_period}")
    if a.tracks < 1:
        p.error(f"--tracks must be >= 1, got {a.tracks}")
    if a.gait not in GAIT_LIBRARY:
        p.error(f"--gait must be one of {list(GAIT_LIBRARY)}, got {a.gait!r}")
    spec = resolve_track("random-table1" if a.track == "random" else a.track)
    if a.table is None:
        a.table = DEFAULT_TABLE if a.track in ("table1", "random") or \
            a.track.endswith(".toml") else GROUNDS_TABLE
    table = MarkerTable.load(a.table)
    runs = []
    for n in range(a.tracks):
        track = random_track(np.random.default_rng(a.seed + n)) if \
            spec == "random-table1" else random_ground_track(np.random.default_rng(a.seed + n)) \
            if spec == "random-grounds" else spec
        walked = walk(track, a.seed + n, a.gait)
        res = classify(walked, table, a.mode, a.matcher, a.noise, a.seed + n, a.max_period)
        res["track"] = [s.__dict__ for s in track.segments]
        res["fell"] = walked["fell"]
        runs.append((track, res))
        if a.tracks == 1:
            print(f"track {a.track}: {len(track.segments)} segments, {track.length:g} m, "
                  f"mode {a.mode}, matcher {a.matcher}, noise {a.noise} rad"
                  f"{', FELL' if walked['fell'] else ''}")
            print(segment_table(res, track))
    keys = ("steady_accuracy", "accuracy_with_gap_fill", "causal_accuracy")
    if a.tracks == 1:
        out = runs[0][1]
    else:
        all_strides = [r for _, res in runs for r in res["strides"]]
        steady = [r for r in all_strides if r["steady"]]
        summary = {
            "steady_accuracy": float(np.mean([r["label_ground"] == r["true_ground"]
                                              for r in steady])),
            "accuracy_with_gap_fill": float(np.mean([r["filled_ground"] == r["true_ground"]
                                                     for r in all_strides])),
            "causal_accuracy": float(np.mean([r["held_ground"] == r["true_ground"]
                                              for r in all_strides])),
            "n_strides": len(all_strides), "n_steady": len(steady),
            "mean_detection_delay_strides": float(np.nanmean(
                [res["summary"]["mean_detection_delay_strides"] for _, res in runs])),
            "max_detection_delay_strides": max(res["summary"]["max_detection_delay_strides"]
                                               for _, res in runs),
            "false_switches": sum(res["summary"]["false_switches"] for _, res in runs),
            "n_table_entries": runs[0][1]["summary"]["n_table_entries"],
            "stiffness_mae_rel": float(np.nanmean([res["summary"]["stiffness_mae_rel"]
                                                   for _, res in runs])),
            "wall_s": sum(res["summary"]["wall_s"] for _, res in runs),
            "per_track": [{k: res["summary"][k] for k in keys} for _, res in runs],
        }
        out = {"summary": summary, "runs": [res for _, res in runs]}
        for i, (_, res) in enumerate(runs):
            s = res["summary"]
            print(f"  track {i:>2} (seed {a.seed + i}): steady {100 * s['steady_accuracy']:.1f}%"
                  f", gap-filled {100 * s['accuracy_with_gap_fill']:.1f}%, "
                  f"{s['n_strides']} strides")
    print_summary(out["summary"], f"{a.tracks} track(s), {a.mode}, {a.matcher}, noise {a.noise}")
    out["config"] = {k: (repo_relative(v) if isinstance(v, Path) else v)
                     for k, v in vars(a).items()}
    out["machine"] = machine()
    if a.json:
        write_json_atomic(a.json, out)
    if a.plot:
        plot_fig6(runs[0][1], runs[0][0], a.plot,
                  f"{a.track}, {a.mode}, {a.matcher} matcher, noise {a.noise} rad, gait {a.gait}")
        print(f"wrote {a.plot}")
    return out


if __name__ == "__main__":
    main()
