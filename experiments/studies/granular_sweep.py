"""SandBot's transition in kind: speed against clock frequency on sand and mud, beside firm
ground (Li et al., PNAS 2009: a RHex-class robot on poppy seeds walks at low limb frequency
and swims slowly past a critical one).

    python experiments/studies/granular_sweep.py [--periods 0.40 0.45 ... 1.00]
                                         [--clocks DUTY PHI_S ...] [--grounds ...]
                                         [--strides 24] [--dt 0.0005] [--seed 0]
                                         [--json OUT] [--plot OUT.png]

For each (duty, stance sweep) pair of ``--clocks`` and each period t_c of ``--periods``, the
clock (t_c, duty, phi_s, 0) walks in steady state on each ground (``gait_sweep.
steady_on_ground``: 3 m of firm approach, then the ground): speed [m/s], reward per metre,
belly fraction, deepest footprint. The stance hip rate phi_s / (duty t_c) [rad/s] is printed
beside the frequency: it is what the grains see.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from experiments.gait_sweep import steady_on_ground  # noqa: E402
from rhex_gym.results_io import machine, pyplot, save_figure, write_json_atomic  # noqa: E402
from rhex_gym.world.gait import Gait  # noqa: E402
from rhex_gym.world.gaits import CONTINUOUS_RANGES  # noqa: E402
from rhex_gym.world.grounds import GROUNDS  # noqa: E402

PERIODS = tuple(round(0.40 + 0.05 * i, 2) for i in range(13))  # [s], the continuous box's t_c
CLOCKS = ((0.65, 1.5), (0.65, 0.9), (0.55, 0.9))  # (duty, phi_s [rad])


def sweep(periods, clocks, grounds, strides: int, dt: float, seed: int, progress=None) -> list:
    cells = []
    jobs = [(duty, phi_s, tc, g) for duty, phi_s in clocks for tc in periods for g in grounds]
    for duty, phi_s, tc, ground in (progress(jobs) if progress else jobs):
        cell = steady_on_ground(Gait(tc, duty, phi_s, 0.0), ground, dt, strides, seed)
        cell.update(period=tc, duty=duty, sweep=phi_s, frequency=1.0 / tc,
                    stance_hip_rate=phi_s / (duty * tc))
        cells.append(cell)
    return cells


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    box = {name: (lo, hi) for name, lo, hi, _ in CONTINUOUS_RANGES}
    p.add_argument("--periods", type=float, nargs="+", default=list(PERIODS),
                   help=f"clock periods t_c [s], in {box['period']}")
    p.add_argument("--clocks", type=float, nargs="+", default=[v for c in CLOCKS for v in c],
                   metavar="DUTY PHI_S",
                   help="(duty, stance sweep [rad]) pairs, one after another")
    p.add_argument("--grounds", nargs="+", default=["k30000", "sand", "mud"],
                   choices=list(GROUNDS), help="grounds (names from rhex_gym/world/grounds.py)")
    p.add_argument("--strides", type=int, default=24, help="strides per cell, the first third "
                   "settling")
    p.add_argument("--dt", type=float, default=0.0005, help="substep [s]")
    p.add_argument("--seed", type=int, default=0, help="reset noise seed")
    p.add_argument("--json", type=Path, default=None, help="write the cells here (JSON)")
    p.add_argument("--plot", type=Path, default=None, help="write the figure here (.png)")
    a = p.parse_args(argv)
    if len(a.clocks) % 2:
        p.error(f"--clocks takes (duty, phi_s) pairs, got {len(a.clocks)} numbers")
    clocks = list(zip(a.clocks[0::2], a.clocks[1::2], strict=True))
    for name, values in (("period", a.periods), ("duty", [d for d, _ in clocks]),
                         ("sweep", [s for _, s in clocks])):
        lo, hi = box[name]
        bad = [v for v in values if not (math.isfinite(v) and lo <= v <= hi)]
        if bad:
            p.error(f"--{'periods' if name == 'period' else 'clocks'}: {name} {bad} outside "
                    f"the continuous action box [{lo}, {hi}]")
    if not (math.isfinite(a.dt) and 0 < a.dt <= 0.002) or a.strides < 6:
        p.error(f"--dt must be in (0, 0.002] s and --strides >= 6, got {a.dt}, {a.strides}")
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        tqdm = None
    cells = sweep(a.periods, clocks, a.grounds, a.strides, a.dt, a.seed,
                  (lambda x: tqdm(x, desc="clock x ground")) if tqdm else None)
    for duty, phi_s in clocks:
        print(f"\nduty {duty}, stance sweep {phi_s} rad: speed [m/s] (reward per metre, belly "
              "fraction)")
        print(f"{'t_c':>5} {'f [Hz]':>6} {'hip [rad/s]':>11}" +
              "".join(f"{g:>22}" for g in a.grounds))
        for tc in a.periods:
            row = {c["ground"]: c for c in cells
                   if (c["duty"], c["sweep"], c["period"]) == (duty, phi_s, tc)}
            first = next(iter(row.values()))
            out = [f"{c['speed']:.3f} ({c['reward_per_metre']:6.2f}, {c['belly_fraction']:.2f})"
                   if c["status"] == "ok" else c["status"].upper() for c in row.values()]
            print(f"{tc:5.2f} {1 / tc:6.2f} {first['stance_hip_rate']:11.2f}" +
                  "".join(f"{s:>22}" for s in out))
    out = {"cells": cells, "clocks": clocks, "periods": a.periods, "grounds": a.grounds,
           "dt": a.dt, "config": {k: str(v) for k, v in vars(a).items()}, "machine": machine()}
    if a.json:
        write_json_atomic(a.json, out)
    if a.plot:
        plot(cells, clocks, a.grounds, a.plot)
        print(f"wrote {a.plot}")
    return out


def plot(cells: list[dict], clocks, grounds, path: Path) -> None:
    plt = pyplot()
    fig, axes = plt.subplots(2, len(clocks), figsize=(4.2 * len(clocks), 6.4), squeeze=False,
                             sharex=True)
    colour = {"k30000": "0.3", "sand": "tab:orange", "mud": "tab:brown", "ice": "tab:blue"}
    for j, (duty, phi_s) in enumerate(clocks):
        for ground in grounds:
            cs = sorted((c for c in cells if (c["duty"], c["sweep"], c["ground"]) ==
                         (duty, phi_s, ground)), key=lambda c: c["frequency"])
            f = [c["frequency"] for c in cs]
            v = [c["speed"] if c["status"] == "ok" else 0.0 for c in cs]
            r = [max(c["reward_per_metre"], -1.0) if c["status"] == "ok" else math.nan
                 for c in cs]
            kw = {"color": colour.get(ground), "marker": "o", "ms": 3, "label": ground}
            axes[0, j].plot(f, v, **kw)
            axes[1, j].plot(f, r, **kw)
        axes[0, j].set_title(f"duty {duty}, stance sweep {phi_s} rad")
        axes[1, j].set_xlabel("clock frequency 1 / t_c [Hz]")
        axes[1, j].axhline(0.0, color="k", lw=0.5)
    axes[0, 0].set_ylabel("speed [m/s]")
    axes[1, 0].set_ylabel("reward per metre (clipped at -1)")
    axes[0, 0].legend()
    fig.suptitle("Walking to swimming: speed against clock frequency (SandBot, Li et al. 2009)")
    save_figure(fig, path)


if __name__ == "__main__":
    main()
