"""The continuous task's ceilings: the best held clock per ground, and what players of those
clocks that know the true ground earn on the evaluation tracks (``docs/continuous_control.md``).

    python experiments/studies/continuous_ceilings.py [--grid 4] [--starts 3] [--strides 24]
        [--preview 0.3] [--tracks 50] [--ood 20] [--wide 0.35 0.45 1.65 0.3] [--json OUT]

1. **Per ground** (the eight of ``grounds.GROUNDS``): reward per metre of a clock held in
   steady state (``gait_sweep.steady_on_ground``: 3 m of firm ground, then ``--strides``
   strides, the last two thirds measured) over the continuous action box
   (``gaits.CONTINUOUS_RANGES``): a grid of ``--grid`` points per axis, then a compass search
   (steps 0.25, 0.125, 0.0625, 0.03125 in action units, each of the 8 axis moves tried, the
   best improving one taken) from the ``--starts`` best grid clocks. Beside it the 12 library
   gaits by the same measure, and the same search in the wider box ``--wide`` (seeded with
   the box's best too; its clocks outside the box played through the discrete library
   route).
2. **Per track**: a player that knows the true ground plays its best clock (the nearest
   library ground's on out-of-distribution grounds, ``policy_eval.TruthPolicy``), without
   preview (the ground under the body at the stride's start) and with ``--preview`` [m] (the
   ground that far ahead), on the 50 held-out tracks, the mixed track and 20
   out-of-distribution tracks; beside it the same player of the 12 library gaits (the
   discrete ceiling, ``results/rl_v2``'s 33.69), and of the wider box's clocks (no preview)
   in an env of that box (``clock_box``).

Writes ``--json`` atomically. About 10 minutes on one core.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from experiments.gait_sweep import steady_on_ground  # noqa: E402
from experiments.policy_eval import TruthPolicy, eval_tracks, play  # noqa: E402
from rhex_gym.results_io import check_writable, machine, write_json_atomic  # noqa: E402
from rhex_gym.world.gait import Gait  # noqa: E402
from rhex_gym.world.gaits import (  # noqa: E402
    CONTINUOUS_RANGES,
    GAIT_LIBRARY,
    continuous_from_gait,
)
from rhex_gym.world.grounds import GROUNDS  # noqa: E402

DT = 0.0005  # [s], the env's substep
STEPS = (0.25, 0.125, 0.0625, 0.03125)  # compass steps [action units]


def clock_score(gait: Gait, ground: str, strides: int, cache: dict) -> float:
    """Reward per metre of ``gait`` held on ``ground`` (-inf: it fell, stalled or diverged).
    A clock inside the box is played as a continuous action, one outside it as a library
    gait inserted for the run."""
    key = (tuple(round(v, 6) for v in fields_of(gait)), ground)
    if key not in cache:
        try:
            continuous_from_gait(gait)
            inside = True
        except ValueError:
            inside = False
        if inside:
            cell = steady_on_ground(gait, ground, DT, strides, seed=0)
        else:
            GAIT_LIBRARY["_ceiling"] = gait
            try:
                cell = steady_on_ground("_ceiling", ground, DT, strides, seed=0)
            finally:
                del GAIT_LIBRARY["_ceiling"]
        cache[key] = cell.get("reward_per_metre", -math.inf) if cell["status"] == "ok" \
            else -math.inf
    return cache[key]


def fields_of(gait: Gait) -> list[float]:
    """(t_c [s], duty [-], phi_s [rad], phi_0 [rad]) as Python floats."""
    return [float(gait.period), float(gait.duty), float(gait.sweep), float(gait.offset)]


def box_gait(a: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> Gait:
    """The clock at ``a`` in [-1, 1]^4 of the box (lo, hi) per field."""
    return Gait(*(lo + (a + 1.0) * 0.5 * (hi - lo)).tolist())


def compass(a0: np.ndarray, score) -> tuple[np.ndarray, float, int]:
    """Compass search from ``a0`` inside [-1, 1]^4: (best point, its score, evaluations)."""
    best, f, evals = a0.copy(), score(a0), 1
    for step in STEPS:
        while True:
            moves = [np.clip(best + s * np.eye(4)[i], -1.0, 1.0)
                     for i in range(4) for s in (step, -step)]
            moves = [m for m in moves if not np.array_equal(m, best)]
            scores = [score(m) for m in moves]
            evals += len(moves)
            j = int(np.argmax(scores))
            if scores[j] <= f + 1e-9:
                break
            best, f = moves[j], scores[j]
    return best, f, evals


def search_ground(ground: str, grid: int, starts: int, strides: int, lo, hi,
                  cache: dict, seeds: tuple = ()) -> dict:
    """Grid, then compass search from the ``starts`` best grid points and from the clocks
    ``seeds`` (each [t_c, duty, phi_s, phi_0]), in the box (lo, hi)."""
    def score(a):
        return clock_score(box_gait(np.asarray(a, float), lo, hi), ground, strides, cache)

    axis = np.linspace(-1.0, 1.0, grid)
    points = [np.array(p) for p in itertools.product(axis, repeat=4)]
    scores = [score(p) for p in points]
    order = np.argsort(scores)[::-1][:starts]
    found = [compass(points[i], score) for i in order]
    found += [compass(np.clip(2.0 * (np.asarray(c) - lo) / (hi - lo) - 1.0, -1.0, 1.0), score)
              for c in seeds]
    a, f, evals = max(found, key=lambda r: r[1])
    g = box_gait(a, lo, hi)
    return {"clock": fields_of(g), "action": [float(v) for v in a], "reward_per_metre": f,
            "grid_best": float(scores[order[0]]),
            "grid_best_clock": fields_of(box_gait(points[order[0]], lo, hi)),
            "evaluations": len(points) + sum(r[2] for r in found)}


def summarise(rows: list[dict]) -> dict:
    """Mean return per set, and the episodes that fell or stalled."""
    out = {}
    for where in ("held_out", "mixed", "ood"):
        r = [e["return"] for e in rows if e["set"] == where]
        out[where] = float(np.mean(r)) if r else None
    out["fell"] = sum(e["fell"] for e in rows)
    out["stalled"] = sum(e["stalled"] for e in rows)
    return out


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--grid", type=int, default=4, help="grid points per axis of the box")
    p.add_argument("--starts", type=int, default=3, help="compass searches per ground")
    p.add_argument("--strides", type=int, default=24, help="strides walked per clock")
    p.add_argument("--preview", type=float, default=0.3,
                   help="the previewing player's look-ahead [m]")
    p.add_argument("--tracks", type=int, default=50, help="held-out tracks")
    p.add_argument("--ood", type=int, default=20, help="out-of-distribution tracks")
    p.add_argument("--wide", type=float, nargs=4, default=[0.35, 0.45, 1.65, 0.3],
                   metavar=("T_MIN", "DUTY_MIN", "SWEEP_MAX", "OFFSET"),
                   help="the wider box: t_c from T_MIN [s], duty from DUTY_MIN [-], phi_s up "
                        "to SWEEP_MAX [rad], phi_0 in [-OFFSET, OFFSET] [rad] (the box: 0.40, "
                        "0.55, 1.50, 0.20; the other bounds are the box's)")
    p.add_argument("--json", type=Path, default=None, help="write the results here (JSON)")
    a = p.parse_args(argv)
    if a.grid < 2 or a.starts < 1 or a.strides < 6 or a.tracks < 1 or a.ood < 0 or \
            a.preview < 0:
        p.error("--grid >= 2, --starts >= 1, --strides >= 6, --tracks >= 1, --ood >= 0 and "
                "--preview >= 0")
    if a.json is not None:
        check_writable(a.json, "--json")
    t0 = time.perf_counter()
    lo = np.array([r[1] for r in CONTINUOUS_RANGES])
    hi = np.array([r[2] for r in CONTINUOUS_RANGES])
    wide_lo = np.array([a.wide[0], a.wide[1], lo[2], -a.wide[3]])
    wide_hi = np.array([hi[0], hi[1], a.wide[2], a.wide[3]])
    if np.any(wide_lo > lo) or np.any(wide_hi < hi):
        p.error(f"--wide must contain the box {list(zip(lo, hi, strict=True))}")
    cache: dict = {}
    per_ground = {}
    for ground in GROUNDS:
        lib = {g: clock_score(GAIT_LIBRARY[g], ground, a.strides, cache) for g in GAIT_LIBRARY}
        best_lib = max(lib, key=lib.get)
        box = search_ground(ground, a.grid, a.starts, a.strides, lo, hi, cache)
        wide = search_ground(ground, a.grid, 1, a.strides, wide_lo, wide_hi, cache,
                             seeds=(box["clock"],))
        per_ground[ground] = {
            "library": lib, "library_best": best_lib, "library_best_per_metre": lib[best_lib],
            "box": box, "wide_box": wide,
            "box_gain": box["reward_per_metre"] / lib[best_lib] - 1.0,
            "wide_gain_over_box": wide["reward_per_metre"] / box["reward_per_metre"] - 1.0}
        print(f"{ground:>7}: library {best_lib} {lib[best_lib]:.3f}, box "
              f"{box['reward_per_metre']:.3f} ({100 * per_ground[ground]['box_gain']:+.1f}%) at "
              f"{np.round(box['clock'], 3).tolist()}, wide box {wide['reward_per_metre']:.3f} "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)
    clocks = {g: np.asarray(r["box"]["action"], np.float32) for g, r in per_ground.items()}
    names = list(GAIT_LIBRARY)
    lib_idx = {g: names.index(r["library_best"]) for g, r in per_ground.items()}
    tracks = eval_tracks(a.tracks, a.ood)
    box_rows = play("proprio", [TruthPolicy(clocks), TruthPolicy(clocks, preview=a.preview)],
                    tracks, action_mode="continuous")
    lib_rows = play("proprio", [TruthPolicy(lib_idx), TruthPolicy(lib_idx, preview=a.preview)],
                    tracks, gaits=names)
    # the wider box's clocks, played by an env whose action box is the wider one
    wide_box = {r[0]: (float(lo_), float(hi_))
                for r, lo_, hi_ in zip(CONTINUOUS_RANGES, wide_lo, wide_hi, strict=True)}
    wide_clocks = {g: np.asarray(r["wide_box"]["action"], np.float32)
                   for g, r in per_ground.items()}
    wide_rows = play("proprio", [TruthPolicy(wide_clocks)], tracks, action_mode="continuous",
                     clock_box=wide_box)
    players = {"box clocks, no preview": summarise(box_rows[0]),
               f"box clocks, {a.preview:g} m preview": summarise(box_rows[1]),
               "library gaits, no preview": summarise(lib_rows[0]),
               f"library gaits, {a.preview:g} m preview": summarise(lib_rows[1]),
               "wide-box clocks, no preview (clock_box)": summarise(wide_rows[0])}
    for k, v in players.items():
        print(f"{k:>32}: held-out {v['held_out']:.2f}, mixed {v['mixed']:.2f}, ood "
              f"{v['ood']:.2f}, fell {v['fell']}, stalled {v['stalled']}")
    out = {"per_ground": per_ground, "players": players,
           "box": {r[0]: [r[1], r[2], r[3]] for r in CONTINUOUS_RANGES},
           "wide_box": {r[0]: [*wide_box[r[0]], r[3]] for r in CONTINUOUS_RANGES},
           "clock_actions": {g: c.tolist() for g, c in clocks.items()},
           "evaluations": len(cache), "wall_s": time.perf_counter() - t0,
           "config": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(a).items()},
           "machine": machine()}
    if a.json is not None:
        write_json_atomic(a.json, out)
        print(f"wrote {a.json}")
    return out


if __name__ == "__main__":
    main()
