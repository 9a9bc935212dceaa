"""What gait choice without preview is worth: hand-written policies an RL agent can at best learn.

    python experiments/studies/no_preview.py [--tracks 12] [--seed 0] [--dt 0.0005] [--lag 3]
                                     [--json OUT]

On the "mixed" track and on ``--tracks`` held-out tracks of the "random" preset (all grounds,
3-15 m segments, drawn from ``--seed``), against every fixed gait of the library:

- ``truth``: the per-ground best gait (``gait_sweep`` steady cells, best reward per metre) for
  the true ground under the body at each stride start;
- ``truth, N strides late``: the same for the ground under the body N = ``--lag`` stride
  starts ago (what a label that needs N strides to see the ground allows);
- ``label``: the same, driven only by ``TerrainLabelObservation``'s held label (static mode,
  the shipped table of all grounds): the best gait for the labelled ground, the best fixed
  gait until the first label. No true ground, no preview.

Also, with the firm-ground best gait held: at each entry into sand or mud, whether the
wrapper's output names that ground within 3 strides (the held label, and the per-stride label
of unsteady strides too).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import numpy as np  # noqa: E402

from experiments.gait_sweep import GAITS, best_on, make_env, steady_on_ground  # noqa: E402
from rhex_gym.results_io import machine, write_json_atomic  # noqa: E402
from rhex_gym.world.grounds import GROUNDS, ground_name  # noqa: E402
from rhex_gym.world.track import mixed_track, random_ground_track  # noqa: E402
from wrappers import TerrainLabelObservation  # noqa: E402

SOFT = ("sand", "mud")
SEE_WITHIN = 3  # strides after entering soft ground within which the label should name it


class TruthPolicy:
    """The best gait for the true ground under the body ``lag`` stride starts ago."""

    def __init__(self, best: dict[str, str], track, lag: int):
        self.best, self.track, self.lag, self.starts = best, track, lag, []

    def __call__(self, x: float, label: str | None) -> int:
        self.starts.append(x)
        x_then = self.starts[max(0, len(self.starts) - 1 - self.lag)]
        return GAITS.index(self.best[ground_name(self.track.segment_at(x_then))])


class LabelPolicy:
    """The best gait for the held label's ground; ``fallback`` until the first label."""

    def __init__(self, best: dict[str, str], fallback: str):
        self.best, self.fallback = best, fallback

    def __call__(self, x: float, label: str | None) -> int:
        return GAITS.index(self.best.get(label, self.fallback) if label else self.fallback)


def play(track, dt: float, seed: int, policy, with_label: bool) -> dict:
    """One episode; ``policy(x, label name or None) -> gait index``. Per stride the trace
    [x at its start, gait index, held label, per-stride label, steady]."""
    env = make_env(track, dt, GAITS, 4000)
    if with_label:
        env = TerrainLabelObservation(env, mode="static")
        name = env.classifier.table.terrain_name
    _, info = env.reset(seed=seed)
    x, label, ret, n, trace = info["x"], None, 0.0, 0, []
    while True:
        action = policy(x, label)
        _, r, term, trunc, info = env.step(action)
        row = [round(x, 4), action]
        if with_label:
            lab = info["terrain_label"]
            label = name(lab["held_label"]) if lab["held_label"] >= 0 else None
            row += [label, name(lab["stride_label"]) if lab["stride_label"] >= 0 else None,
                    bool(lab["steady"])]
        trace.append(row)
        ret, n, x = ret + r, n + 1, info["x"]
        if term or trunc:
            return {"return": ret, "strides": n, "x": x, "stalled": bool(info["stalled"]),
                    "fell": bool(info["fell"]), "completed": bool(trunc and not term and
                                                                  not info["stalled"]),
                    "trace": trace}


def soft_entries(track, trace: list) -> list[dict]:
    """Per entry into sand or mud: whether the held label, or the per-stride label, named it
    within SEE_WITHIN strides of the first stride that started on it."""
    out = []
    grounds = [ground_name(track.segment_at(row[0])) for row in trace]
    for i, g in enumerate(grounds):
        if g in SOFT and (i == 0 or grounds[i - 1] != g):
            window = trace[i:i + SEE_WITHIN]
            out.append({"x": trace[i][0], "ground": g,
                        "held": any(row[2] == g for row in window),
                        "held_or_stride": any(g in (row[2], row[3]) for row in window)})
    return out


def evaluate(n_tracks: int, seed: int, dt: float, lag: int, progress=None,
             label: bool = True) -> dict:
    """``label=False``: only the true-ground policies (the shipped marker table is built at
    dt = 0.5 ms; the label policies need a table of the same substep)."""
    cells = {(c["gait"], c["ground"]): c for c in
             (steady_on_ground(g, gr, dt, 30, seed) for g in GAITS for gr in GROUNDS)}
    best = {gr: best_on(cells, GAITS, gr) for gr in GROUNDS}
    rng = np.random.default_rng(seed)
    tracks = {"mixed": mixed_track()} | {f"random-{i}": random_ground_track(rng)
                                         for i in range(n_tracks)}
    firm_best = best["k30000"]
    episodes: dict[str, dict] = {}
    entries = []
    items = progress(tracks.items()) if progress else tracks.items()
    for name, track in items:
        row = {f"fixed {g}": play(track, dt, seed, lambda x, lab, i=i: i, False)
               for i, g in enumerate(GAITS)}
        row["truth"] = play(track, dt, seed, TruthPolicy(best, track, 0), False)
        row[f"truth, {lag} strides late"] = play(track, dt, seed, TruthPolicy(best, track, lag),
                                                 False)
        episodes[name] = row
        if label:
            held = play(track, dt, seed, lambda x, lab: GAITS.index(firm_best), True)
            entries += [e | {"track": name} for e in soft_entries(track, held["trace"])]
    # the best fixed gait over the tracks: the label policy falls back on it
    random_names = [t for t in tracks if t != "mixed"]
    mean = {g: float(np.mean([episodes[t][f"fixed {g}"]["return"] for t in random_names]))
            for g in GAITS}
    best_fixed = max(GAITS, key=lambda g: mean[g])
    for name, track in tracks.items() if label else ():
        episodes[name]["label"] = play(track, dt, seed, LabelPolicy(best, best_fixed), True)
    summary = {}
    for p in episodes["mixed"]:
        eps = [episodes[t][p] for t in random_names]
        summary[p] = {"mixed_return": episodes["mixed"][p]["return"],
                      "random_mean_return": float(np.mean([e["return"] for e in eps])),
                      "stalls": sum(episodes[t][p]["stalled"] for t in tracks),
                      "falls": sum(episodes[t][p]["fell"] for t in tracks)}
    base = summary[f"fixed {best_fixed}"]
    mixed_best_fixed = max(GAITS, key=lambda g: summary[f"fixed {g}"]["mixed_return"])
    mixed_base = summary[f"fixed {mixed_best_fixed}"]
    for s in summary.values():
        s["mixed_gain"] = s["mixed_return"] / mixed_base["mixed_return"] - 1.0
        s["random_gain"] = s["random_mean_return"] / base["random_mean_return"] - 1.0
    return {"best_gait_per_ground": best, "best_fixed_gait_random": best_fixed,
            "best_fixed_gait_mixed": mixed_best_fixed, "summary": summary,
            "soft_entries": entries,
            "soft_entries_seen_held": float(np.mean([e["held"] for e in entries]))
            if entries else None,
            "soft_entries_seen_held_or_stride": float(np.mean([e["held_or_stride"]
                                                               for e in entries]))
            if entries else None,
            "cells": list(cells.values()), "episodes": episodes,
            "tracks": {k: t.to_toml() for k, t in tracks.items()}}


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--tracks", type=int, default=12, help="held-out random tracks")
    p.add_argument("--seed", type=int, default=0, help="draws the tracks; reset noise")
    p.add_argument("--dt", type=float, default=0.0005, help="substep [s]")
    p.add_argument("--lag", type=int, default=3, help="strides of delay of the late truth "
                   "policy")
    p.add_argument("--no-label", action="store_true", help="only the true-ground policies "
                   "(needed at another --dt: the shipped marker table is for 0.5 ms)")
    p.add_argument("--json", type=Path, default=None, help="write the results here (JSON)")
    a = p.parse_args(argv)
    if not a.no_label and a.dt != 0.0005:
        p.error(f"--dt {a.dt}: the shipped marker table is built at dt = 0.0005 s; pass "
                "--no-label to play only the true-ground policies")
    if a.tracks < 1:
        p.error(f"--tracks must be >= 1, got {a.tracks}")
    if a.lag < 0:
        p.error(f"--lag must be >= 0 strides, got {a.lag}")
    if not (math.isfinite(a.dt) and 0 < a.dt <= 0.002):
        p.error(f"--dt must be in (0, 0.002] s, got {a.dt}")
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        tqdm = None
    out = evaluate(a.tracks, a.seed, a.dt, a.lag,
                   (lambda x: tqdm(list(x), desc="tracks")) if tqdm else None, not a.no_label)
    print(f"\nbest gait per ground: {out['best_gait_per_ground']}")
    print(f"best fixed gait: mixed {out['best_fixed_gait_mixed']}, random tracks "
          f"{out['best_fixed_gait_random']} (dt = {a.dt * 1e3:g} ms)")
    print(f"  {'policy':<24} {'mixed':>7} {'gain':>7} {'random, mean':>13} {'gain':>7} "
          f"{'stalled/fell':>12}")
    for name, s in out["summary"].items():
        print(f"  {name:<24} {s['mixed_return']:7.2f} {100 * s['mixed_gain']:+6.1f}% "
              f"{s['random_mean_return']:13.2f} {100 * s['random_gain']:+6.1f}% "
              f"{s['stalls']:>7}/{s['falls']}")
    n = len(out["soft_entries"])
    if n:
        print(f"entries into sand or mud with {out['best_gait_per_ground']['k30000']} held: "
              f"{n}; named within {SEE_WITHIN} strides by the held label in "
              f"{100 * out['soft_entries_seen_held']:.0f}%, by the held or the per-stride label "
              f"in {100 * out['soft_entries_seen_held_or_stride']:.0f}%")
    out["config"] = {k: str(v) for k, v in vars(a).items()}
    out["machine"] = machine()
    if a.json:
        write_json_atomic(a.json, out)
    return out


if __name__ == "__main__":
    main()
