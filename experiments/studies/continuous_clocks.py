"""The terrain label under continuous actions: random clocks from the box, one per walk.

    python experiments/studies/continuous_clocks.py [--clocks 20] [--seed 0]
        [--json results/continuous_clocks.json]

Draws ``--clocks`` actions uniformly from the continuous action box [-1, 1]^4 (each a clock
of ``gaits.CONTINUOUS_RANGES``) and walks each one, held for the whole walk, on Table I
(table ``table1``) and on the mixed track (table ``grounds``) under
``TerrainLabelObservation``. The wrapper simulates the table's entries for each clock at its
first steady stride (``rhex_gym.bridge.clock_entries``). Reports per track the share of steady
strides labelled with the true ground, the steady strides with no label (the target is
none), and the simulation seconds per clock; per walk in ``walks``. First, the seconds one
entry takes for the default gait on each ground (run it on an idle machine).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import numpy as np  # noqa: E402

from rhex_gym.bridge.marker_tables import simulate_marker  # noqa: E402
from rhex_gym.bridge.walks import classify_walk  # noqa: E402
from rhex_gym.results_io import (
    machine,  # noqa: E402
    write_json_atomic,  # noqa: E402
)
from rhex_gym.world.gaits import GAIT_LIBRARY, gait_from_continuous  # noqa: E402
from rhex_gym.world.grounds import GROUNDS  # noqa: E402

TRACKS = (("table1", "table1"), ("mixed", "grounds"))  # (track, table)


def entry_cost(repeats: int = 3) -> dict:
    """Seconds to simulate one table entry (``marker_tables.simulate_marker``) of the default
    gait on each ground of ``rhex_gym/world/grounds.py``: the median of ``repeats`` runs each."""
    gait = tuple(float(x) for x in GAIT_LIBRARY["default"].as_array())
    out = {}
    for name, props in GROUNDS.items():
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            simulate_marker(gait, props)
            times.append(time.perf_counter() - t0)
        out[name] = statistics.median(times)
    print("seconds per entry, default gait: " +
          ", ".join(f"{k} {v:.3f}" for k, v in out.items()), flush=True)
    return out


def run(clocks: int, seed: int) -> dict:
    actions = np.random.default_rng(seed).uniform(-1.0, 1.0, size=(clocks, 4))
    out = {"clocks": clocks, "seed": seed, "machine": machine(), "tracks": {},
           "entry_seconds_default_gait": entry_cost()}
    for track, table in TRACKS:
        walks = []
        for i, a in enumerate(actions):
            t0 = time.perf_counter()
            w = classify_walk(track, None, seed=i, table=table, action=a)
            w.pop("per_stride")
            w["action"] = [float(x) for x in a]
            w["wall_seconds"] = time.perf_counter() - t0
            walks.append(w)
            frac = w["correct_fraction"]
            print(f"{track} clock {i}: {gait_from_continuous(a)}: {w['steady']} steady, "
                  f"{w['correct']} right" + (f" ({100 * frac:.1f}%)" if frac is not None
                                             else "") +
                  f", {w['steady_without_label']} without label, "
                  f"{w['simulation_seconds']:.2f} s simulating", flush=True)
        steady = sum(w["steady"] for w in walks)
        right = sum(w["correct"] for w in walks)
        sims = [w["simulation_seconds"] for w in walks if w["clocks_simulated"]]
        out["tracks"][track] = {
            "table": table, "steady": steady, "correct": right,
            "correct_fraction": right / steady if steady else None,
            "steady_without_label": sum(w["steady_without_label"] for w in walks),
            "walks_with_steady_strides": sum(w["steady"] > 0 for w in walks),
            "median_simulation_seconds_per_clock": statistics.median(sims) if sims else None,
            "walks": walks}
        s = out["tracks"][track]
        print(f"== {track}: {right}/{steady} steady strides right "
              f"({100 * s['correct_fraction']:.1f}%), {s['steady_without_label']} without "
              f"label; median {s['median_simulation_seconds_per_clock']:.2f} s per clock")
    return out


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--clocks", type=int, default=20, help="random clocks (one walk each)")
    p.add_argument("--seed", type=int, default=0, help="seed of the clocks")
    p.add_argument("--json", type=Path, default=Path("results/continuous_clocks.json"),
                   help="write the results here")
    a = p.parse_args(argv)
    if a.clocks < 1:
        p.error(f"--clocks must be >= 1, got {a.clocks}")
    out = run(a.clocks, a.seed)
    write_json_atomic(a.json, out)
    print(f"wrote {a.json}")
    return out


if __name__ == "__main__":
    main()
