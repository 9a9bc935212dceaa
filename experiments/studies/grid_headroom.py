"""Headroom of gait choice over a whole clock grid, both sides drawn from the same clocks.

    python experiments/studies/grid_headroom.py [--search results/gait_search.json ...]
                                        [--dt 0.0005] [--strides 24] [--seed 0] [--json OUT]

``gait_sweep.py`` measures the headroom on the ``"mixed"`` track with the 9-gait library: the
per-ground best library gait against the best single library gait. This script asks the same
question of every clock that ``gait_search.py`` measured on all grounds of the mixed track, so
that the answer does not hang on which gaits the library holds. From the steady-state cells
(reward per metre on each ground) it estimates each clock's mixed-track return as
``sum over grounds of segment length [m] x reward per metre``; the best single clock is the one
with the highest estimate among clocks that survive every ground, and the per-ground best takes,
ground by ground, the best clock that survives that ground. Transitions between grounds are not
in the estimate. The printed ``gait_sweep.py --extra`` command offers the chosen clocks (and
``allround``) on the mixed track itself, where ``gait_sweep.py`` picks again from its own
30-stride cells, with its 0.6 m safety margin at boundaries: a check of the estimate, not a
replay of it.

Two filters, each applied to both sides alike:

- ``followable``: hip rates (stance and recirculation) below the motor's no-load speed, the
  library's rule; ``all``: no rate limit.
- ``robust``: the clock's measured grid neighbours (the next measured value up and down along
  each of t_c, duty, phi_s, phi_0, the other three held) also survive the ground(s) it is
  picked for, so that no pick sits at a bog-down, fall or divergence edge. Neighbours never
  measured on that ground (gait_search's stage-1 gate skips them) and the far side of the
  grid's border do not count against a clock.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from rhex_gym.results_io import machine, write_json_atomic  # noqa: E402
from rhex_gym.world.gait import Gait  # noqa: E402
from rhex_gym.world.gaits import GAIT_LIBRARY  # noqa: E402
from rhex_gym.world.grounds import MIXED_SEQUENCE  # noqa: E402
from rhex_gym.world.params import RobotParams  # noqa: E402

Clock = tuple[float, float, float, float]  # (t_c [s], duty [-], phi_s [rad], phi_0 [rad])


def mixed_lengths(sequence=MIXED_SEQUENCE) -> dict[str, float]:
    """Metres of each ground on the mixed track."""
    out: dict[str, float] = defaultdict(float)
    for name, length in sequence:
        out[name] += length
    return dict(out)


def load_cells(paths: list[Path], dt: float, strides: int, seed: int) -> dict[Clock, dict]:
    """clock -> ground -> cell, from ``gait_search.py`` JSON files (cells at dt, strides, seed)."""
    cells: dict[Clock, dict] = defaultdict(dict)
    for path in paths:
        try:
            data = json.loads(Path(path).read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise ValueError(f"--search {path}: cannot read a gait_search.py JSON ({e})") from e
        for c in data.get("cells", []):
            if (math.isclose(c.get("dt", -1.0), dt) and c.get("strides") == strides
                    and c.get("seed") == seed and "params" in c):
                cells[tuple(round(float(v), 6) for v in c["params"])][c["ground"]] = c
    return dict(cells)


def hip_rate(clock: Clock) -> float:
    """The fastest hip rate the clock asks for [rad/s]: stance or recirculation."""
    gait = Gait(*clock)
    return max(gait.stance_rate, gait.recirculation_rate)


def survives(cells: dict[Clock, dict], clock: Clock, ground: str) -> bool:
    c = cells.get(clock, {}).get(ground)
    return c is not None and c.get("status") == "ok"


def neighbours(cells: dict[Clock, dict], clock: Clock, ground: str) -> list[Clock]:
    """The nearest measured clocks above and below ``clock`` along each axis (the other three
    axes equal), among those measured on ``ground``."""
    out = []
    for axis in range(4):
        line = sorted(q for q in cells if ground in cells[q] and
                      all(q[j] == clock[j] for j in range(4) if j != axis))
        values = [q[axis] for q in line]
        if clock[axis] not in values:
            continue
        k = values.index(clock[axis])
        out += [line[i] for i in (k - 1, k + 1) if 0 <= i < len(line)]
    return out


def robust_on(cells: dict[Clock, dict], clock: Clock, ground: str) -> bool:
    return survives(cells, clock, ground) and all(
        survives(cells, q, ground) for q in neighbours(cells, clock, ground))


def headroom(cells: dict[Clock, dict], lengths: dict[str, float], pool: list[Clock],
             robust: bool = False) -> dict:
    """Best single clock against the per-ground best clock, by the steady-state estimate."""
    ok = robust_on if robust else survives

    def rpm(clock: Clock, ground: str) -> float:
        return cells[clock][ground]["reward_per_metre"]

    complete = [c for c in pool if all(ok(cells, c, g) for g in lengths)]
    if not complete:
        return {"error": "no clock of the pool survives every ground"}
    estimate = {c: sum(length * rpm(c, g) for g, length in lengths.items()) for c in complete}
    fixed = max(estimate, key=estimate.get)
    per_ground = {}
    for g in lengths:
        options = [c for c in pool if ok(cells, c, g)]
        per_ground[g] = max(options, key=lambda c, g=g: rpm(c, g))
    best = sum(length * rpm(per_ground[g], g) for g, length in lengths.items())
    return {"clocks": len(pool), "complete": len(complete), "fixed": list(fixed),
            "fixed_estimate": estimate[fixed], "fixed_hip_rate": hip_rate(fixed),
            "per_ground": {g: {"clock": list(c), "reward_per_metre": rpm(c, g),
                               "hip_rate": hip_rate(c)} for g, c in per_ground.items()},
            "per_ground_estimate": best, "headroom_fraction": best / estimate[fixed] - 1.0}


def sweep_command(result: dict, dt: float) -> str:
    """The gait_sweep.py call that plays the picked clocks on the mixed track itself (library
    gaits by name, with ``allround``, the library's best single gait, always among them)."""
    library = {tuple(round(v, 6) for v in (g.period, g.duty, g.sweep, g.offset)): name
               for name, g in GAIT_LIBRARY.items()}
    picks = [tuple(result["fixed"])] + [tuple(v["clock"]) for v in result["per_ground"].values()]
    names = ["allround"] + [library[c] for c in picks if c in library]
    extras = [c for c in dict.fromkeys(picks) if c not in library]
    return (f"python experiments/gait_sweep.py --dt {dt:g} --gaits "
            + " ".join(dict.fromkeys(names))
            + "".join(f" --extra g{i} {' '.join(f'{v:g}' for v in c)}"
                      for i, c in enumerate(extras)))


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--search", type=Path, nargs="+", default=[Path("results/gait_search.json")],
                   help="gait_search.py JSON files (their cells are pooled)")
    p.add_argument("--dt", type=float, default=0.0005, help="substep of the cells used [s]")
    p.add_argument("--strides", type=int, default=24,
                   help="strides per cell of the cells used (gait_search.py --strides)")
    p.add_argument("--seed", type=int, default=0,
                   help="reset noise seed of the cells used (gait_search.py --seed)")
    p.add_argument("--json", type=Path, default=None, help="write the results here (JSON)")
    a = p.parse_args(argv)
    try:
        cells = load_cells(a.search, a.dt, a.strides, a.seed)
    except ValueError as e:
        p.error(str(e))
    lengths = mixed_lengths()
    measured = [c for c in cells if all(g in cells[c] for g in lengths)]
    if not measured:
        p.error(f"no clock in {[str(s) for s in a.search]} was measured on every ground of the "
                f"mixed track ({', '.join(lengths)}) at dt {a.dt}, {a.strides} strides, "
                f"seed {a.seed}")
    limit = RobotParams().no_load_speed
    pools = {"followable": [c for c in measured if hip_rate(c) < limit], "all": measured}
    results = {}
    print(f"{len(measured)} clocks measured on every ground of the mixed track "
          f"({', '.join(f'{g} {m:g} m' for g, m in lengths.items())}); steady-state estimate "
          "of the mixed-track return")
    for pool_name, pool in pools.items():
        for robust in (False, True):
            name = f"{pool_name}{', robust' if robust else ''}"
            r = headroom(cells, lengths, pool, robust) if pool else {"error": "empty pool"}
            results[name] = r
            if "error" in r:
                print(f"\n{name}: {r['error']}")
                continue
            print(f"\n{name} ({r['clocks']} clocks, {r['complete']} survive every ground): "
                  f"per-ground best {r['per_ground_estimate']:.2f} against best single clock "
                  f"{r['fixed_estimate']:.2f} {tuple(r['fixed'])} ({r['fixed_hip_rate']:.1f} "
                  f"rad/s): headroom {100 * r['headroom_fraction']:.1f}%")
            for g, v in r["per_ground"].items():
                print(f"  {g:<7} {tuple(v['clock'])}  {v['reward_per_metre']:.3f} per metre, "
                      f"hip rate {v['hip_rate']:.1f} rad/s")
            print("  on the track itself: " + sweep_command(r, a.dt))
    out = {"results": results, "lengths": lengths, "motor_no_load_speed": limit,
           "config": {k: str(v) for k, v in vars(a).items()}, "machine": machine()}
    if a.json:
        write_json_atomic(a.json, out)
        print(f"\nwrote {a.json}")
    return out


if __name__ == "__main__":
    main()
