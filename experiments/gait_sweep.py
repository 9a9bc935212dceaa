"""Every gait on every ground: does the right gait depend on the ground?

    python experiments/gait_sweep.py [--dt 0.0005] [--strides 30] [--seed 0]
                                     [--gaits G ...] [--extra NAME T_C DUTY PHI_S PHI_0]
                                     [--lookahead 0.6] [--lags 0 1.0] [--min-segment 3]
                                     [--json OUT] [--plot OUT.png]

Part 1: each library gait on a long uniform track of each ground of ``rhex_gym/world/grounds.py``:
steady speed, cost of transport (motor energy plus idle power), reward per stride and per
metre, falls and stalls. Part 2, the headroom: on the ``"mixed"`` track, the return of every
single fixed gait, against the return of the per-ground best gait (switching by the true ground
LOOKAHEAD ahead of the body; the upper bound of pure gait choice), and of the per-ground best
gait without preview (the ground ``--lags`` metres behind the body: what a terrain label that
identifies the ground under the robot allows), and of that label plus odometry and the prior
that no segment is shorter than ``--min-segment`` (``segment_prior_policy``). Each (gait,
ground) cell arrives in steady state from 3 m of firm ground, as on a real track.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import rhex_gym  # noqa: E402,F401
from rhex_gym.results_io import machine, pyplot, save_figure, write_json_atomic  # noqa: E402
from rhex_gym.world.gait import Gait  # noqa: E402
from rhex_gym.world.gaits import GAIT_LIBRARY, V1_GAITS, continuous_from_gait  # noqa: E402
from rhex_gym.world.grounds import GROUNDS, MIXED_SHORTEST, ground_name, ground_segment  # noqa: E402
from rhex_gym.world.params import SimParams  # noqa: E402
from rhex_gym.world.track import RANDOM_SEGMENT_LENGTH, Track  # noqa: E402

# the RL study's action set: BipedRHex-v1's nine gaits, the library its stored policies were
# trained with (results/gait_sweep.json holds their cells); --gaits takes any library gaits
GAITS = list(V1_GAITS)


def make_env(track, dt: float, gaits=GAITS, max_steps: int = 2000, **kwargs):
    return gym.make("rhex_gym:BipedRHex-v2", track=track, gaits=list(gaits),
                    sim=SimParams(dt=dt), max_episode_steps=max_steps, **kwargs)


APPROACH = 3.0  # [m] of firm k30000 ground to reach steady state before the ground under test
# [m]: the per-ground policy changes gait this far before a new ground, about 3 strides of the
# walking gaits, so that the new gait's limit cycle has settled (it converges in 2-5 strides).
LOOKAHEAD = 0.6


def steady_on_ground(gait: str | Gait, ground: str, dt: float, strides: int, seed: int,
                     max_steps: int = 2000) -> dict:
    """Arrive in steady state from firm ground, then walk ``strides`` strides on the ground;
    "stalled" if the approach takes more than ``max_steps`` strides. ``gait``: a library name,
    or any clock of the continuous action box. ``belly_fraction``: of the measured strides'
    substeps, those with the belly on the ground."""
    track = Track([ground_segment("k30000", APPROACH), ground_segment(ground, 1000.0)])
    if isinstance(gait, Gait):
        env = make_env(track, dt, GAITS, max_steps, action_mode="continuous")
        action = continuous_from_gait(gait)
        gait = list(gait.as_array().round(4).tolist())
    else:
        env, action = make_env(track, dt, [gait], max_steps), 0
    _, info = env.reset(seed=seed)
    i, depth = -1, 0.0
    term = trunc = False
    while info["x"] < APPROACH + 0.3 and not (term or trunc):
        *_, term, trunc, info = env.step(action)
        depth = max(depth, info["max_footprint_depth"])
    if trunc and not term and info["x"] < APPROACH + 0.3:  # too slow: max_steps strides
        return {"gait": gait, "ground": ground, "status": "stalled", "failed_at_stride": -1,
                "max_sink": depth}
    settle = strides // 3
    dx = energy = t = rew = belly = 0.0
    for i in range(strides):
        if not term:
            _, r, term, trunc, info = env.step(action)
            depth = max(depth, info["max_footprint_depth"])
        if term:
            return {"gait": gait, "ground": ground, "status": "fell" if info["fell"] else
                    "diverged", "failed_at_stride": i,
                    "max_sink": depth}
        if i >= settle:
            dx += info["forward_speed"] * info["gait"]["period"]
            energy += info["energy_total"]
            t += info["gait"]["period"]
            rew += r
            belly += info["belly_fraction"] * info["gait"]["period"]
    n = strides - settle
    if dx <= 0.0:
        return {"gait": gait, "ground": ground, "status": "stalled", "failed_at_stride": -1,
                "max_sink": depth}
    weight = env.unwrapped.robot.total_mass * 9.81
    return {"gait": gait, "ground": ground, "status": "ok", "speed": dx / t,
            "cost_of_transport": energy / (weight * dx), "reward_per_stride": rew / n,
            "reward_per_metre": rew / dx, "max_sink": depth,  # max_sink: deepest footprint
            "belly_fraction": belly / t}


def best_on(cells: dict, gaits: list[str], ground: str) -> str:
    """The gait of ``gaits`` with the best reward per metre on ``ground`` (failed: -inf)."""
    return max(gaits, key=lambda g: cells[g, ground].get("reward_per_metre", -math.inf))


def per_ground_policy(cells: dict, track, gaits: list[str] | None = None,
                      lookahead: float = LOOKAHEAD):
    """The per-ground best gait given the true ground: among the gaits that survive every
    ground within ``lookahead`` [m] behind and ahead of the body (feet reach both ways), the
    one with the best reward per metre on the ground under the body. Returns an index into
    ``gaits`` (default: the library)."""
    gaits = GAITS if gaits is None else gaits

    def policy(x: float) -> int:
        here = ground_name(track.segment_at(x))
        near = {ground_name(track.segment_at(x + d)) for d in (-lookahead, 0.0, lookahead)}
        safe = [g for g in gaits if all(cells[g, gr]["status"] == "ok" for gr in near)]
        return gaits.index(best_on(cells, safe or gaits, here))
    return policy


def reactive_policy(cells: dict, track, gaits: list[str] | None = None, lag: float = 0.0):
    """The best gait for the ground the body was on ``lag`` [m] ago, with no preview: what a
    terrain label that identifies the ground under the robot, ``lag`` late, allows at best
    (a perfect classifier; the real one needs 2-5 strides of steady state). Greedy: it does
    not know what comes next, so it does not avoid gaits that fail on other grounds. Like
    every policy here it is asked at the start of a stride, with x where the last one ended,
    so lag 0 switches at the first stride that starts on the new ground. Before the track's
    start it plays the first segment's ground."""
    gaits = GAITS if gaits is None else gaits

    def policy(x: float) -> int:
        return gaits.index(best_on(cells, gaits, ground_name(track.segment_at(x - lag))))
    return policy


def safe_gaits(cells: dict, gaits: list[str]) -> list[str]:
    """The gaits that survive every ground (steady-state status "ok"); all if none does."""
    return [g for g in gaits if all(cells[g, gr]["status"] == "ok" for gr in GROUNDS)] or gaits


def segment_prior_policy(cells: dict, track, gaits: list[str] | None = None, lag: float = 0.0,
                         min_length: float = RANDOM_SEGMENT_LENGTH[0],
                         margin: float = LOOKAHEAD):
    """A perfect terrain label ``lag`` [m] late, plus odometry and the prior that no segment
    is shorter than ``min_length`` [m] (the "random" preset's shortest): no preview. When the
    label changes, the new segment began after the last stride start that still had the old
    label (less the lag), so it cannot end before that point plus ``min_length``. Until the
    body is within ``margin`` of that point (the per-ground policy's switching distance), it
    plays the best gait for the labelled ground; after it, the best of the gaits that survive
    every ground. The first segment starts at the track's origin. Stateful: one per episode,
    asked once per stride in order. Unlike ``per_ground_policy`` it does not check the ground
    behind the body: at lags below LOOKAHEAD it may switch while the rear foot is still on
    the old ground (no bog-down came of it on the mixed track)."""
    gaits = GAITS if gaits is None else gaits
    safe = safe_gaits(cells, gaits)
    label, last_x, earliest_end = None, None, 0.0

    def policy(x: float) -> int:
        nonlocal label, last_x, earliest_end
        now = ground_name(track.segment_at(x - lag))
        if now != label:
            earliest_end = (0.0 if last_x is None else last_x - lag) + min_length
            label = now
        last_x = x
        return gaits.index(best_on(cells, gaits if x + margin < earliest_end else safe, now))
    return policy


def episode_return(track_name: str, dt: float, seed: int, policy,
                   gaits: list[str] | None = None) -> dict:
    """One episode on a track; ``policy(x) -> index into gaits`` (x: body position [m]).
    ``trace``: per stride, [x at its end [m], gait index, forward speed [m/s], reward]."""
    env = make_env(track_name, dt, GAITS if gaits is None else gaits)
    _, info = env.reset(seed=seed)
    ret, n, x = 0.0, 0, info["x"]
    trace = []
    while True:
        action = policy(x)
        _, r, term, trunc, info = env.step(action)
        ret += r
        n += 1
        x = info["x"]
        trace.append([round(x, 4), action, round(info["forward_speed"], 4), round(r, 5)])
        if term or trunc:
            break
    return {"return": ret, "strides": n, "x": x, "stalled": bool(info["stalled"]),
            "fell": bool(info["fell"]), "completed": bool(trunc and not term),
            "trace": trace}


def episode_end(r: dict) -> str:
    return "completed" if r["completed"] else ("STALLED" if r["stalled"] else
                                               ("FELL" if r["fell"] else "stopped"))


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--dt", type=float, default=0.0005, help="substep [s]")
    p.add_argument("--strides", type=int, default=30, help="strides per (gait, ground)")
    p.add_argument("--seed", type=int, default=0,
                   help="reset noise seed of every cell and episode")
    p.add_argument("--gaits", nargs="+", default=GAITS, choices=list(GAIT_LIBRARY), metavar="GAIT",
                   help="the library gaits to offer (names from rhex_gym/world/gaits.py)")
    p.add_argument("--extra", nargs=5, action="append", default=[],
                   metavar=("NAME", "T_C", "DUTY", "PHI_S", "PHI_0"),
                   help="also sweep this clock (added to the library for this run only)")
    p.add_argument("--lookahead", type=float, default=LOOKAHEAD,
                   help="per-ground policy: switch gait this far before a new ground [m]")
    p.add_argument("--lags", type=float, nargs="*", default=[0.0, 1.0],
                   help="also play the per-ground best gait without preview, for the ground "
                        "this far behind the body [m] (a terrain label's delay)")
    p.add_argument("--min-segment", type=float, default=RANDOM_SEGMENT_LENGTH[0],
                   help="the label policies' prior: no segment is shorter than this [m] "
                        "(the random preset's shortest by default)")
    p.add_argument("--json", type=Path, default=None,
                   help="write the cells and the mixed-track episodes here (JSON)")
    p.add_argument("--plot", type=Path, default=None,
                   help="write the reward-per-metre heat map here (.png)")
    a = p.parse_args(argv)
    if not all(math.isfinite(v) and 0.0 <= v <= 5.0 for v in a.lags):
        p.error(f"--lags must be in [0, 5] m, got {a.lags}")
    if not (math.isfinite(a.min_segment) and a.min_segment > 0.0):
        p.error(f"--min-segment must be a positive length [m], got {a.min_segment}")
    if not (math.isfinite(a.lookahead) and 0.0 <= a.lookahead <= 5.0):
        p.error(f"--lookahead must be in [0, 5] m, got {a.lookahead}")
    gaits = list(dict.fromkeys(a.gaits))
    for name, *values in a.extra:
        if name in GAIT_LIBRARY:
            p.error(f"--extra: {name!r} is already a library gait")
        try:
            GAIT_LIBRARY[name] = Gait(*(float(v) for v in values))
        except ValueError as e:
            p.error(f"--extra {name}: {e}")
        gaits.append(name)
    if not (math.isfinite(a.dt) and 0 < a.dt <= 0.002) or a.strides < 6:
        p.error(f"--dt must be in (0, 0.002] s and --strides >= 6, got {a.dt}, {a.strides}")
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        def tqdm(x, **_):
            return x
    cells = [steady_on_ground(g, gr, a.dt, a.strides, a.seed)
             for g, gr in tqdm([(g, gr) for g in gaits for gr in GROUNDS], desc="gait x ground")]
    table = {(c["gait"], c["ground"]): c for c in cells}
    best = {}
    for gr in GROUNDS:
        ok = [c for c in cells if c["ground"] == gr and c["status"] == "ok"]
        best[gr] = max(ok, key=lambda c: c["reward_per_metre"])["gait"] if ok else gaits[0]

    print(f"\nreward per metre (speed m/s, CoT) per gait and ground, dt = {a.dt * 1e3:g} ms; "
          "FELL = fell")
    print(f"{'gait':<9}" + "".join(f"{gr:>19}" for gr in GROUNDS))
    for g in gaits:
        row = []
        for gr in GROUNDS:
            c = table[g, gr]
            row.append(f"{c['reward_per_metre']:5.2f} ({c['speed']:.2f},"
                       f"{c['cost_of_transport']:4.1f})" if c["status"] == "ok"
                       else c["status"].upper()[:4])
        print(f"{g:<9}" + "".join(f"{s:>19}" for s in row))
    print("best gait per ground: " + ", ".join(f"{gr}: {g}" for gr, g in best.items()))
    print("deepest footprint [mm] on penetrable ground: " + "; ".join(
        f"{gr}: " + ", ".join(f"{g} {1e3 * table[g, gr]['max_sink']:.0f}" for g in gaits)
        for gr in GROUNDS if GROUNDS[gr].get("bearing")))

    fixed = {g: episode_return("mixed", a.dt, a.seed, lambda _x, i=i: i, gaits)
             for i, g in enumerate(gaits)}
    from rhex_gym.world.track import mixed_track

    oracle = episode_return("mixed", a.dt, a.seed,
                            per_ground_policy(table, mixed_track(), gaits, a.lookahead), gaits)
    reactive = {f"{lag:g}": episode_return("mixed", a.dt, a.seed,
                                           reactive_policy(table, mixed_track(), gaits, lag),
                                           gaits) for lag in dict.fromkeys(a.lags)}
    if a.min_segment > MIXED_SHORTEST:
        print(f"warning: --min-segment {a.min_segment:g} m is longer than the mixed track's "
              f"shortest segment ({MIXED_SHORTEST:g} m): the prior is false there")
    prior = {f"{lag:g}": episode_return("mixed", a.dt, a.seed,
                                        segment_prior_policy(table, mixed_track(), gaits, lag,
                                                             a.min_segment, a.lookahead),
                                        gaits) for lag in dict.fromkeys(a.lags)}
    best_fixed = max(fixed, key=lambda g: fixed[g]["return"])
    headroom = oracle["return"] / fixed[best_fixed]["return"] - 1.0
    print("\nmixed track: return of each fixed gait, and of the per-ground best gait")
    for g, r in fixed.items():
        print(f"  {g:<9} {r['return']:7.2f}  ({r['strides']} strides, x = {r['x']:.1f} m, "
              f"{episode_end(r)})")
    print(f"  {'per-ground':<9} {oracle['return']:7.2f}  ({oracle['strides']} strides, "
          f"x = {oracle['x']:.1f} m)")
    print(f"headroom: per-ground best beats the best fixed gait ({best_fixed}) by "
          f"{100 * headroom:.1f}% of return")
    for lag, r in reactive.items():
        print(f"no preview: the best gait for the ground {lag} m behind the body returns "
              f"{r['return']:.2f} ({r['strides']} strides, x = {r['x']:.1f} m, "
              f"{episode_end(r)})")
    for lag, r in prior.items():
        gain = r["return"] / fixed[best_fixed]["return"] - 1.0
        print(f"no preview, segments >= {a.min_segment:g} m: the label {lag} m late plus "
              f"odometry returns {r['return']:.2f} ({100 * gain:+.1f}% against {best_fixed}; "
              f"{r['strides']} strides, x = {r['x']:.1f} m, {episode_end(r)})")
    out = {"dt": a.dt, "cells": cells, "best_gait_per_ground": best,
           "mixed": {"fixed": fixed, "per_ground_best": oracle, "best_fixed_gait": best_fixed,
                     "headroom_fraction": headroom, "reactive_by_lag_m": reactive,
                     "segment_prior_by_lag_m": prior, "min_segment": a.min_segment},
           "lookahead": a.lookahead, "gaits": gaits,
           "config": {k: str(v) for k, v in vars(a).items()}, "machine": machine()}
    if a.json:
        write_json_atomic(a.json, out)
    if a.plot:
        plot_heatmap(cells, a.plot, a.dt, gaits)
        print(f"wrote {a.plot}")
    return out


def plot_heatmap(cells: list[dict], path: Path, dt: float, gaits: list[str]) -> None:
    plt = pyplot()
    status = {(c["gait"], c["ground"]): c["status"] for c in cells}

    grounds = list(GROUNDS)
    z = np.full((len(gaits), len(grounds)), np.nan)
    for c in cells:
        if c["status"] == "ok":
            z[gaits.index(c["gait"]), grounds.index(c["ground"])] = c["reward_per_metre"]
    fig, ax = plt.subplots(figsize=(8.5, 4.2))
    im = ax.imshow(z, cmap="viridis", aspect="auto")
    for i, g in enumerate(gaits):
        for j, gr in enumerate(grounds):
            ax.text(j, i, status[g, gr][:5] if np.isnan(z[i, j]) else f"{z[i, j]:.2f}",
                    ha="center",
                    va="center", color="w" if np.isnan(z[i, j]) or z[i, j] < 0.4 else "k",
                    fontsize=8)
    ax.set_xticks(range(len(grounds)), grounds)
    ax.set_yticks(range(len(gaits)), gaits)
    ax.set_title(f"Reward per metre by gait and ground (dt = {dt * 1e3:g} ms)")
    fig.colorbar(im, ax=ax, label="reward per metre")
    save_figure(fig, path)


if __name__ == "__main__":
    main()
