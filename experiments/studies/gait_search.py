"""Grid search of the Buehler-clock space: are there gaits far more efficient than the library's?

    python experiments/studies/gait_search.py [--periods 0.40 0.45 ...] [--duties 0.50 ...]
                                      [--sweeps 0.6 ...] [--offsets -0.2 ...]
                                      [--dt 0.0005] [--strides 24] [--seed 0] [--gate 0.62]
                                      [--max-rate W]
                                      [--soft-all | --no-soft-all] [--dt-check 3] [--top 15]
                                      [--json OUT]

Each candidate ``Gait(t_c, duty, phi_s, phi_0)`` of the grid is inserted at run time into
``rhex_gym.world.gaits.GAIT_LIBRARY`` (as ``c0000``, ``c0001``, ...; the library file is not
changed)
and measured by ``gait_sweep.steady_on_ground`` (steady state from 3 m of firm ground, then
``--strides`` strides on the ground under test). Stage 1: every candidate on the stiffest and the
softest Table I ground (k30000, k5000). Stage 2: the candidates ok on both with reward per metre
above ``--gate`` on both, on the remaining grounds (k15000, k10000, k8000, sand, mud, ice). With
``--soft-all`` (default) every candidate is also run on sand and mud, for the separate question of
the best gait on penetrable ground whatever it does on firm ground. The library gaits are run
the same way for reference. Then the top ``--top`` candidates by mean reward per metre over the
five stiffnesses are tabulated, with the best on sand and on mud, and the top ``--dt-check``
are rerun at half the substep on k30000, k5000 and sand.

The library's ``run`` and ``allround`` were picked from these three runs (one JSON, cells
shared; about 8 min here): ``run`` the best on firm ground of the second, away from the falls at
t_c <= 0.35 s; ``allround`` the best summed over the mixed track's grounds:

    python experiments/studies/gait_search.py --json results/gait_search.json
    python experiments/studies/gait_search.py --periods 0.35 0.375 0.40 0.425 0.45 \
        --duties 0.50 0.55 0.60 --sweeps 1.05 1.2 1.35 1.5 --offsets 0.1 0.2 0.3 \
        --json results/gait_search.json
    python experiments/studies/gait_search.py --periods 0.45 0.50 0.55 0.60 \
        --duties 0.60 0.65 0.70 0.75 --sweeps 0.75 0.9 1.05 --offsets -0.3 -0.2 -0.1 0.0 \
        --gate -100 --json results/gait_search.json

``results/gait_search_unrestricted.json`` (for ``grid_headroom.py``) is a copy of that file
extended without the motor limit, on every ground (about 2 min here):

    cp results/gait_search.json results/gait_search_unrestricted.json
    python experiments/studies/gait_search.py --max-rate 1000 --gate -100 --dt-check 0 \
        --periods 0.45 0.50 0.55 --duties 0.60 0.65 0.70 0.75 --sweeps 0.75 0.9 1.05 \
        --offsets -0.2 -0.1 0.0 --json results/gait_search_unrestricted.json
    python experiments/studies/gait_search.py --max-rate 1000 --gate -100 --dt-check 0 \
        --periods 0.35 0.375 0.40 0.425 --duties 0.50 0.55 0.60 --sweeps 1.2 1.35 1.5 \
        --offsets 0.1 0.2 0.3 --json results/gait_search_unrestricted.json

Resumable: if ``--json OUT`` exists, its finished cells (matched by gait parameters, ground, dt,
strides and seed) are reused; the file is rewritten every few candidates.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from experiments.gait_sweep import steady_on_ground  # noqa: E402
from rhex_gym.gait_admission import admission  # noqa: E402
from rhex_gym.results_io import machine, write_json_atomic  # noqa: E402
from rhex_gym.world.gait import Gait  # noqa: E402
from rhex_gym.world.gaits import GAIT_LIBRARY, V1_GAITS  # noqa: E402
from rhex_gym.world.params import RobotParams  # noqa: E402

STIFF = ("k30000", "k15000", "k10000", "k8000", "k5000")
STAGE1 = ("k30000", "k5000")
STAGE2 = ("k15000", "k10000", "k8000", "sand", "mud", "ice")
ALL_GROUNDS = STIFF + ("sand", "mud", "ice")
DT_CHECK_GROUNDS = ("k30000", "k5000", "sand")
LIBRARY = dict(GAIT_LIBRARY)  # the library gaits, before any candidate is inserted


def admitted_bests(table: dict, gaits: dict, base: list[str], cands: list[str]) -> dict:
    """Per ground: the best of ``base`` (the library searched against) and the best candidate
    that beats it and passes ``gait_admission.admission``, with the candidates above it
    that were refused and why. ``table``: gait -> ground -> cell."""
    verdict: dict[str, str] = {}
    out = {}
    for gr in ALL_GROUNDS:
        lib = max(base, key=lambda n: rpm(table[n].get(gr)))
        above = sorted((n for n in cands if rpm(table[n].get(gr)) > rpm(table[lib].get(gr))),
                       key=lambda n: rpm(table[n][gr]), reverse=True)
        best, refused = None, []
        for n in above:
            if n not in verdict:
                verdict[n] = admission(Gait(*gaits[n]))
            if verdict[n] == "ok":
                best = n
                break
            refused.append({"gait": n, "params": list(gaits[n]), "reward_per_metre":
                            rpm(table[n][gr]), "why": verdict[n]})
        row = {"library_best": lib, "library_reward_per_metre": rpm(table[lib][gr]),
               "refused": refused, "admitted_best": best}
        if best is not None:
            row.update(params=list(gaits[best]), reward_per_metre=rpm(table[best][gr]),
                       gain=rpm(table[best][gr]) / rpm(table[lib][gr]) - 1.0)
        out[gr] = row
    return out
def _key(params, ground: str, dt: float, strides: int, seed: int) -> str:
    return json.dumps([[round(float(v), 6) for v in params], ground, round(dt, 9), strides, seed])


class Cells:
    """The (gait parameters, ground, dt, strides, seed) -> cell cache, saved to the JSON."""

    def __init__(self, path: Path | None):
        self.path, self.cells, self.reused, self.run = path, {}, 0, 0
        if path is not None and path.exists():
            for c in json.loads(path.read_text()).get("cells", []):
                self.cells[_key(c["params"], c["ground"], c["dt"], c["strides"], c["seed"])] = c

    def get(self, name: str, params, ground: str, dt: float, strides: int, seed: int) -> dict:
        k = _key(params, ground, dt, strides, seed)
        if k in self.cells:
            self.reused += 1
            return self.cells[k]
        try:
            gait = Gait(*params)
        except ValueError as e:  # rejected by Gait validation: skipped
            c = {"status": "invalid", "error": str(e)}
        else:
            GAIT_LIBRARY[name] = gait  # steady_on_ground makes an env with gaits=[name]
            try:
                c = steady_on_ground(name, ground, dt, strides, seed)
            except ValueError as e:
                c = {"status": "invalid", "error": str(e)}
            finally:
                if name not in LIBRARY:
                    del GAIT_LIBRARY[name]
        c.update(gait=name, ground=ground, params=list(params), dt=dt, strides=strides, seed=seed)
        self.cells[k] = c
        self.run += 1
        return c


def _followable(params, limit: float) -> bool:
    """A valid clock whose stance and recirculation rates stay below ``limit`` [rad/s]."""
    try:
        gait = Gait(*params)
    except ValueError:
        return False
    return max(gait.stance_rate, gait.recirculation_rate) < limit


def rpm(c: dict | None) -> float:
    return c["reward_per_metre"] if c is not None and c.get("status") == "ok" else -math.inf


def fmt(c: dict | None) -> str:
    if c is None:
        return "-"
    return f"{c['reward_per_metre']:.3f}" if c["status"] == "ok" else c["status"][:6]


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--periods", type=float, nargs="+", default=[0.40, 0.45, 0.50, 0.55, 0.60],
                   help="clock periods t_c of the grid [s]")
    p.add_argument("--duties", type=float, nargs="+", default=[0.50, 0.55, 0.60, 0.65],
                   help="duty factors t_s / t_c of the grid [-]")
    p.add_argument("--sweeps", type=float, nargs="+", default=[0.6, 0.75, 0.9, 1.05],
                   help="stance sweeps phi_s of the grid [rad]")
    p.add_argument("--offsets", type=float, nargs="+", default=[-0.2, -0.1, 0.0, 0.1, 0.2],
                   help="stance offsets phi_0 of the grid [rad]")
    p.add_argument("--dt", type=float, default=0.0005, help="substep [s]")
    p.add_argument("--strides", type=int, default=24, help="strides per (gait, ground)")
    p.add_argument("--seed", type=int, default=0, help="reset noise seed of every cell")
    p.add_argument("--max-rate", type=float, default=None,
                   help="skip clocks whose hip rates reach this [rad/s] (None: the motor's "
                        "no-load speed, as for the library)")
    p.add_argument("--gate", type=float, default=0.62,
                   help="stage-2 gate: reward per metre on both k30000 and k5000 above this")
    p.add_argument("--soft-all", action=argparse.BooleanOptionalAction, default=True,
                   help="run every candidate on sand and mud too")
    p.add_argument("--dt-check", type=int, default=3, help="rerun the top N at dt / 2")
    p.add_argument("--top", type=int, default=15,
                   help="candidates to tabulate (best mean reward per metre over the five "
                        "stiffnesses)")
    p.add_argument("--base-library", type=int, choices=(1, 2), default=2,
                   help="the library the search measures against: 1, BipedRHex-v1's nine "
                        "gaits; 2, all of rhex_gym.world.gaits.GAIT_LIBRARY")
    p.add_argument("--admit", action="store_true",
                   help="per ground, the best candidate that beats the library there and "
                        "passes the library's admission test (rhex_gym.gait_admission)")
    p.add_argument("--json", type=Path, default=None,
                   help="write the cells and results here (JSON); its finished cells are "
                        "reused if it exists")
    a = p.parse_args(argv)
    if not (math.isfinite(a.dt) and 0 < a.dt <= 0.002) or a.strides < 6:
        p.error(f"--dt must be in (0, 0.002] s and --strides >= 6, got {a.dt}, {a.strides}")

    t0 = time.time()
    cache = Cells(a.json)
    limit = RobotParams().no_load_speed if a.max_rate is None else a.max_rate
    grid = [g for g in itertools.product(a.periods, a.duties, a.sweeps, a.offsets)
            if _followable(g, limit)]
    cands = {f"c{i:04d}": tuple(g) for i, g in enumerate(grid)}
    base = list(V1_GAITS) if a.base_library == 1 else list(LIBRARY)
    gaits = {**{n: (LIBRARY[n].period, LIBRARY[n].duty, LIBRARY[n].sweep, LIBRARY[n].offset)
                for n in base}, **cands}
    table: dict[str, dict[str, dict]] = {n: {} for n in gaits}
    dt_check: dict[str, dict] = {}
    admitted: dict[str, dict] = {}

    def save(done: bool = False) -> dict:
        out = {"dt": a.dt, "strides": a.strides, "seed": a.seed, "gate": a.gate,
               "gaits": {n: list(v) for n, v in gaits.items()},
               "cells": list(cache.cells.values()), "dt_check": dt_check, "admitted": admitted,
               "base_library": a.base_library, "finished": done,
               "wall_time_s": time.time() - t0,
               "config": {k: str(v) for k, v in vars(a).items()}, "machine": machine()}
        if a.json:
            write_json_atomic(a.json, out)
        return out

    def cell(n: str, gr: str, dt: float = a.dt) -> dict:
        return cache.get(n, gaits[n], gr, dt, a.strides, a.seed)

    try:
        for i, n in enumerate(gaits):
            for gr in STAGE1:
                table[n][gr] = cell(n, gr)
            passed = all(rpm(table[n][gr]) > a.gate for gr in STAGE1) or n in base
            for gr in STAGE2:
                if passed or (a.soft_all and gr in ("sand", "mud")):
                    table[n][gr] = cell(n, gr)
            if i % 10 == 9:
                save()
                print(f"  {i + 1}/{len(gaits)} gaits, {cache.run} cells run, {cache.reused} "
                      f"reused, {time.time() - t0:.0f} s", flush=True)
    finally:
        save()

    def mean_stiff(n: str) -> float:
        v = [rpm(table[n].get(gr)) for gr in STIFF]
        return sum(v) / len(v)

    def row(n: str) -> str:
        g = gaits[n]
        sink = "".join(f"{1e3 * table[n][gr]['max_sink']:6.1f}" if "max_sink" in
                       table[n].get(gr, {}) else f"{'-':>6}" for gr in ("sand", "mud"))
        m = mean_stiff(n)
        return (f"{n:<9}{g[0]:5.2f}{g[1]:5.2f}{g[2]:6.2f}{g[3]:6.2f}"
                + "".join(f"{fmt(table[n].get(gr)):>8}" for gr in ALL_GROUNDS)
                + f"{(f'{m:.3f}' if math.isfinite(m) else '-'):>8}{sink}")

    head = (f"{'gait':<9}{'t_c':>5}{'duty':>5}{'phi_s':>6}{'phi_0':>6}"
            + "".join(f"{gr:>8}" for gr in ALL_GROUNDS) + f"{'mean5k':>8}{'sinkS':>6}{'sinkM':>6}")
    ranked = sorted(cands, key=mean_stiff, reverse=True)
    n_pass = sum(all(rpm(table[n][gr]) > a.gate for gr in STAGE1) for n in cands)
    print(f"\n{len(cands)} candidates, {n_pass} passed the gate ({a.gate} on {', '.join(STAGE1)}); "
          f"reward per metre, dt = {a.dt * 1e3:g} ms, {a.strides} strides; mean5k = mean over "
          "the five stiffnesses; sinkS/M = deepest footprint on sand/mud [mm]; bog-down beyond 50")
    print("library:\n" + head)
    for n in base:
        print(row(n))
    print(f"top {a.top} candidates:\n" + head)
    for n in ranked[:a.top]:
        if math.isfinite(mean_stiff(n)):
            print(row(n))
    for gr in ("sand", "mud", "ice", "k30000", "k5000"):
        best = sorted((n for n in cands if rpm(table[n].get(gr)) > -math.inf),
                      key=lambda n: rpm(table[n][gr]), reverse=True)[:5]
        print(f"best on {gr} (short: {fmt(table['short'][gr])}):\n" + head)
        for n in best:
            print(row(n))

    check = [n for n in ranked[:a.dt_check] if math.isfinite(mean_stiff(n))]
    for n in check:
        dt_check[n] = {}
        for gr in DT_CHECK_GROUNDS:
            base = table[n].get(gr) or cell(n, gr)
            half = cell(n, gr, a.dt / 2)
            ch = rpm(half) / rpm(base) - 1.0 if rpm(base) > 0 and rpm(half) > -math.inf \
                else None
            dt_check[n][gr] = {"base": rpm(base), "half_dt": rpm(half),
                               "status": base["status"], "status_half_dt": half["status"],
                               "relative_change": ch}
    if check:
        print(f"\ndt check: reward per metre at dt = {a.dt * 1e3:g} ms and {a.dt * 5e2:g} ms")
        for n, d in dt_check.items():
            print(f"  {n}: " + "; ".join(
                f"{gr} {fmt({'reward_per_metre': v['base'], 'status': v['status']})} -> "
                + (f"{v['half_dt']:.3f} ({100 * v['relative_change']:+.1f}%)"
                   if v["relative_change"] is not None else v["status_half_dt"])
                for gr, v in d.items()))
    if a.admit:
        admitted.update(admitted_bests(table, gaits, base, list(cands)))
        print("\nper ground: the library's best, and the best candidate above it that passes "
              "the admission test (rhex_gym.gait_admission)")
        for gr, r in admitted.items():
            best = (f"{r['admitted_best']} {tuple(r['params'])} {r['reward_per_metre']:.3f} "
                    f"({100 * r['gain']:+.1f}%)" if r["admitted_best"] else "none")
            why = "; ".join(f"{x['gait']} {tuple(x['params'])} {x['reward_per_metre']:.3f}: "
                            f"{x['why']}" for x in r["refused"][:3])
            print(f"  {gr:<7} {r['library_best']} {r['library_reward_per_metre']:.3f} -> {best}"
                  + (f"; refused {len(r['refused'])}, first: {why}" if r["refused"] else ""))
    out = save(done=True)
    print(f"{cache.run} cells run, {cache.reused} reused, {time.time() - t0:.0f} s"
          + (f"; wrote {a.json}" if a.json else ""))
    return out


if __name__ == "__main__":
    main()
