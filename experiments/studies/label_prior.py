"""Can the terrain label help without preview? The label, odometry and a shortest-segment prior.

    python experiments/studies/label_prior.py [--min-segment 6] [--max-delay 1.5] [--tracks 12]
                                      [--seed 0] [--json OUT]

A cautious label policy: it plays the per-ground best gait only where no boundary can come
(``no_preview.py`` has the greedy one): if no segment is shorter than ``--min-segment`` [m],
a ground just recognised reaches at least that far beyond where it began.
On the "mixed" track (shortest segment 6 m; left out when ``--min-segment`` is longer, since
the prior would be false there) and on ``--tracks`` random tracks over all grounds with
segments of ``--min-segment`` to 15 m (the "random" preset otherwise), it compares:

- ``allround``, the best fixed gait, and the per-ground best with 0.6 m of preview (the upper
  bound of ``gait_sweep.py``);
- a perfect label 0 and 1 m late with the prior (``gait_sweep.segment_prior_policy``);
- the real static classifier (``TerrainLabelObservation``, the shipped table of all grounds)
  with the prior: when its held label changes, the new ground is taken to have begun at most
  ``--max-delay`` [m] before. The true delay of every change is recorded, to check that bound.

Reads the steady-state cells of ``results/gait_sweep.json`` (which gait is best and which
survive, per ground). Per policy: mean return, stalls and falls.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import rhex_gym  # noqa: E402,F401
from experiments.gait_sweep import (  # noqa: E402
    GAITS,
    LOOKAHEAD,
    best_on,
    per_ground_policy,
    safe_gaits,
    segment_prior_policy,
)
from rhex_gym.results_io import machine, write_json_atomic  # noqa: E402
from rhex_gym.world.grounds import GROUNDS, MIXED_SHORTEST, ground_name  # noqa: E402
from rhex_gym.world.track import (  # noqa: E402
    RANDOM_SEGMENT_LENGTH,  # noqa: E402
    mixed_track,
    random_ground_track,
)
from wrappers import TerrainLabelObservation  # noqa: E402
from wrappers.core.table import MarkerTable  # noqa: E402
from wrappers.gym.observation import DEFAULT_TABLE  # noqa: E402

SWEEP = Path(__file__).resolve().parents[2] / "results" / "gait_sweep.json"


class ClassifierPriorPolicy:
    """The prior of ``segment_prior_policy`` on the real classifier's held label: a change of
    label to ground G at x means G began at ``x - max_delay`` or later, so reaches at least
    ``x - max_delay + min_length``; the best gait for G is played while the body is more than
    ``margin`` short of that, the best surviving gait otherwise, and while the label is
    unknown. ``changes`` records (x, label) at every change.

    Any change of the held label counts as a new segment, including a relabel within one
    (none was seen on the tracks of this script: every change named the ground under the
    body). ``max_delay`` is an assumption, checked only by ``label_delays`` afterwards: a label
    that comes later than it makes the policy run past the segment's end. The trailing side is
    not checked (as ``per_ground_policy`` does): the label comes only after steady strides on
    the new ground, 0.44 m or more past the boundary here."""

    def __init__(self, cells: dict, gaits: list[str], names: dict[int, str], min_length: float,
                 max_delay: float, margin: float = LOOKAHEAD):
        self.cells, self.gaits, self.names = cells, gaits, names
        self.safe = safe_gaits(cells, gaits)
        self.fallback = max(self.safe, key=lambda g: sum(
            cells[g, gr].get("reward_per_metre", -math.inf) for gr in GROUNDS))
        self.min_length, self.max_delay, self.margin = min_length, max_delay, margin
        self.label, self.earliest_end, self.changes = -1, -math.inf, []

    def __call__(self, x: float, label: int) -> int:
        if label != self.label:
            self.label = label
            self.earliest_end = x - self.max_delay + self.min_length
            self.changes.append((x, self.names.get(label, "unknown")))
        if label < 0:
            return self.gaits.index(self.fallback)
        ground = self.names[label]
        pool = self.gaits if x + self.margin < self.earliest_end else self.safe
        return self.gaits.index(best_on(self.cells, pool, ground))


def play(track, seed: int, policy, with_label: bool) -> dict:
    """One episode; ``policy(x) -> gait index``, or ``policy(x, label)`` with the label."""
    env = gym.make("rhex_gym:BipedRHex-v2", track=track, gaits=GAITS, max_episode_steps=4000)
    if with_label:
        env = TerrainLabelObservation(env, mode="static")
    _, info = env.reset(seed=seed)
    x, label, ret, n = info["x"], -1, 0.0, 0
    while True:
        _, r, term, trunc, info = env.step(policy(x, label) if with_label else policy(x))
        ret, n, x = ret + r, n + 1, info["x"]
        if with_label:
            label = int(info["terrain_label"]["held_label"])
        if term or trunc:
            return {"return": ret, "strides": n, "x": x, "stalled": bool(info["stalled"]),
                    "fell": bool(info["fell"])}


def label_delays(track, changes: list[tuple[float, str]]) -> list[dict]:
    """Per label change: how far past the start of the true segment under the body it came
    [m], and whether the label names that segment's ground."""
    out = []
    for x, name in changes:
        i = track.segment_index(x)
        out.append({"x": x, "label": name, "ground": ground_name(track.segments[i]),
                    "delay": x - track.starts[i]})
    return out


def evaluate(min_segment: float, max_delay: float, n_tracks: int, seed: int) -> dict:
    cells = {(c["gait"], c["ground"]): c for c in json.loads(SWEEP.read_text())["cells"]}
    table = MarkerTable.load(DEFAULT_TABLE)
    names = {i: table.terrain_name(i) for i in table.terrain_ids}
    rng = np.random.default_rng(seed)
    # the prior must hold on every track played: mixed only if its segments are long enough
    tracks = ({"mixed": mixed_track()} if min_segment <= MIXED_SHORTEST else {}) | {
        f"random-{i}": random_ground_track(rng, length=(min_segment, RANDOM_SEGMENT_LENGTH[1]))
        for i in range(n_tracks)}
    allround = GAITS.index("allround")
    policies = {
        "allround": lambda t: (lambda _x: allround),
        "per-ground best, 0.6 m preview": lambda t: per_ground_policy(cells, t),
        "perfect label, prior": lambda t: segment_prior_policy(cells, t, lag=0.0,
                                                               min_length=min_segment),
        "perfect label 1 m late, prior": lambda t: segment_prior_policy(cells, t, lag=1.0,
                                                                        min_length=min_segment),
    }
    results: dict[str, dict] = {}
    delays = []
    for name, track in tracks.items():
        row = {p: play(track, seed, make(track), False) for p, make in policies.items()}
        real = ClassifierPriorPolicy(cells, GAITS, names, min_segment, max_delay)
        row["classifier label, prior"] = play(track, seed, real, True)
        delays += [d | {"track": name} for d in label_delays(track, real.changes)]
        results[name] = row
        print(f"  {name}: " + ", ".join(f"{p} {r['return']:.2f}" for p, r in row.items()))
    summary = {}
    for p in next(iter(results.values())):
        eps = [results[t][p] for t in tracks if t != "mixed"]
        summary[p] = {"mixed_return": results["mixed"][p]["return"] if "mixed" in results
                      else math.nan,
                      "random_mean_return": float(np.mean([e["return"] for e in eps]))
                      if eps else math.nan,
                      "stalls": sum(results[t][p]["stalled"] for t in tracks),
                      "falls": sum(results[t][p]["fell"] for t in tracks)}
    known = [d for d in delays if d["label"] != "unknown"]
    longest: dict[str, float] = {}
    for d in known:
        if d["label"] == d["ground"]:
            longest[d["ground"]] = max(longest.get(d["ground"], 0.0), d["delay"])
    return {"summary": summary, "episodes": results, "label_changes": delays,
            "longest_label_delay_m": longest,
            "wrong_label_changes": sum(d["label"] != d["ground"] for d in known),
            "tracks": {k: t.to_toml() for k, t in tracks.items()}}


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--min-segment", type=float, default=6.0,
                   help="shortest segment [m]: the prior, and the random tracks' shortest")
    p.add_argument("--max-delay", type=float, default=1.5,
                   help="the classifier policy's bound on the label's delay [m]")
    p.add_argument("--tracks", type=int, default=12, help="random tracks (0: mixed only)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the random tracks and of every episode's reset")
    p.add_argument("--json", type=Path, default=None, help="write the results here (JSON)")
    a = p.parse_args(argv)
    if not (math.isfinite(a.min_segment) and 0.0 < a.min_segment <= RANDOM_SEGMENT_LENGTH[1]):
        p.error(f"--min-segment must be in (0, {RANDOM_SEGMENT_LENGTH[1]}] m, "
                f"got {a.min_segment}")
    if not (math.isfinite(a.max_delay) and 0.0 <= a.max_delay < a.min_segment):
        p.error(f"--max-delay must be in [0, --min-segment) m, got {a.max_delay}")
    if a.tracks < 0:
        p.error(f"--tracks must be >= 0, got {a.tracks}")
    if a.min_segment > MIXED_SHORTEST:
        if a.tracks == 0:
            p.error(f"--min-segment {a.min_segment:g} m is longer than the mixed track's "
                    f"shortest segment ({MIXED_SHORTEST:g} m) and --tracks is 0")
        print(f"--min-segment {a.min_segment:g} m is longer than the mixed track's shortest "
              f"segment ({MIXED_SHORTEST:g} m): the prior is false there, mixed left out")
    out = evaluate(a.min_segment, a.max_delay, a.tracks, a.seed)
    base = out["summary"]["allround"]
    print(f"\nsegments >= {a.min_segment:g} m; classifier policy's delay bound "
          f"{a.max_delay:g} m")
    print(f"  {'policy':<32} {'mixed':>7} {'vs allround':>11} {'random, mean':>13} "
          f"{'vs allround':>11} {'stalled/fell':>12}")
    for name, s in out["summary"].items():
        gain_m = 100 * (s["mixed_return"] / base["mixed_return"] - 1)  # nan: not played
        gain_r = 100 * (s["random_mean_return"] / base["random_mean_return"] - 1)
        print(f"  {name:<32} {s['mixed_return']:7.2f} {gain_m:+10.1f}% "
              f"{s['random_mean_return']:13.2f} {gain_r:+10.1f}% "
              f"{s['stalls']:>7}/{s['falls']}")
    print(f"classifier label: {len(out['label_changes'])} changes, "
          f"{out['wrong_label_changes']} naming another ground than the one under the body; "
          "longest delay past the boundary [m] of a right one: " + ", ".join(
              f"{g} {v:.2f}" for g, v in sorted(out["longest_label_delay_m"].items())))
    out["config"] = {k: str(v) for k, v in vars(a).items()}
    out["machine"] = machine()
    if a.json:
        write_json_atomic(a.json, out)
    return out


if __name__ == "__main__":
    main()
