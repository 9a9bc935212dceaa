"""Evaluate trained gait-choice policies against the baselines and the label ablation.

    python experiments/evaluate_policies.py RUN_DIRS... --tracks N --seed S
        [--json OUT] [--plot OUT.png]

On N held-out random tracks over all grounds (seeds S, S+1, ...) and on the "mixed" track:
every run (grouped by arm), the best single fixed gait, the per-ground best gait given the true
ground (the upper bound of pure gait choice, see gait_sweep.py), and the ablation: each
``label`` policy with its label replaced by a constant at test time. Metrics per episode:
return, distance, cost of transport, falls and stalls; per arm the mean over seeds with a
95% interval (Student t over the per-seed means).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from experiments._common import machine, pyplot, save_figure, write_json_atomic  # noqa: E402
from experiments.arms import make_env  # noqa: E402
from experiments.gait_sweep import GAITS, per_ground_policy  # noqa: E402
from experiments.train_sb3 import load_policy  # noqa: E402
from rhex_gym.params import GRAVITY  # noqa: E402

# Student t quantiles t_0.975(df), df = seeds - 1
T95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306,
       9: 2.262, 10: 2.228}
SWEEP = Path(__file__).resolve().parents[1] / "results" / "gait_sweep.json"


def run_episode(arm: str, track, seed: int, act, blind_label: bool = False) -> dict:
    """``act(obs, x, track) -> gait index``. ``blind_label``: the label part of the observation
    is replaced by its reset value (no label) at every step."""
    env = make_env(arm, track=track)
    obs, info = env.reset(seed=seed)
    base = env.unwrapped
    n_inner = base.observation_space.shape[0]
    constant = obs[n_inner:].copy() if blind_label else None
    x0 = x = info["x"]
    ret, energy, n, term, trunc = 0.0, 0.0, 0, False, False
    while not (term or trunc):
        if blind_label:
            obs = obs.copy()
            obs[n_inner:] = constant
        _, r, term, trunc, info = env.step(act(obs, x, base.track))
        obs = _
        ret += r
        energy += info["energy_total"]
        x = info["x"]
        n += 1
    dist = x - x0
    weight = base.robot.total_mass * GRAVITY
    return {"return": ret, "distance": dist, "strides": n,
            "cost_of_transport": energy / (weight * dist) if dist > 0 else math.inf,
            "fell": bool(info["fell"]), "stalled": bool(info["stalled"])}


def summarise(episodes: list[dict]) -> dict:
    keys = ("return", "distance", "cost_of_transport")
    out = {k: float(np.mean([e[k] for e in episodes if math.isfinite(e[k])] or [math.nan]))
           for k in keys}
    out["falls"] = int(sum(e["fell"] for e in episodes))
    out["stalls"] = int(sum(e["stalled"] for e in episodes))
    out["episodes"] = len(episodes)
    return out


def interval(values: list[float]) -> tuple[float, float]:
    """(mean, 95% half-width) over seeds."""
    v = np.asarray(values, float)
    if len(v) < 2:
        return float(v.mean()), math.nan
    t = T95.get(len(v) - 1, 1.96)
    return float(v.mean()), float(t * v.std(ddof=1) / math.sqrt(len(v)))


def evaluate(run_dirs: list[Path], n_tracks: int, seed: int) -> dict:
    tracks = [("random", seed + i) for i in range(n_tracks)] + [("mixed", seed)]
    cells = {(c["gait"], c["ground"]): c for c in json.loads(SWEEP.read_text())["cells"]}

    def evaluate_policy(arm, act, blind=False):
        eps = [run_episode(arm, t, s, act, blind) for t, s in tracks]
        return {"held_out": summarise(eps[:-1]), "mixed": summarise(eps[-1:]),
                "episodes": eps}

    results: dict[str, list] = defaultdict(list)
    for d in run_dirs:
        cfg = json.loads((d / "config.json").read_text())
        policy = load_policy(d)

        def act(obs, _x, _t, policy=policy):
            return policy(obs)

        res = evaluate_policy(cfg["arm"], act)
        res["run"] = str(d)
        results[cfg["arm"]].append(res)
        if cfg["arm"] == "label":
            blind = evaluate_policy("label", act, blind=True)
            blind["run"] = str(d)
            results["label (label held constant)"].append(blind)
        print(f"  {d}: {cfg['arm']}, held-out return {res['held_out']['return']:.2f}")
    fixed = {g: evaluate_policy("proprio", lambda o, x, t, i=i: i) for i, g in enumerate(GAITS)}
    best_fixed = max(fixed, key=lambda g: fixed[g]["held_out"]["return"])
    results[f"baseline: best fixed gait ({best_fixed})"] = [fixed[best_fixed]]

    def per_ground(obs, x, track):
        return per_ground_policy(cells, track)(x)

    results["baseline: per-ground best gait (true ground)"] = [evaluate_policy("proprio",
                                                                               per_ground)]
    table = {}
    for arm, runs in results.items():
        row = {}
        for where in ("held_out", "mixed"):
            for metric in ("return", "distance", "cost_of_transport"):
                row[f"{where}_{metric}"] = interval([r[where][metric] for r in runs])
            row[f"{where}_falls"] = sum(r[where]["falls"] for r in runs)
            row[f"{where}_stalls"] = sum(r[where]["stalls"] for r in runs)
        row["seeds"] = len(runs)
        table[arm] = row
    return {"table": table, "runs": {k: [{kk: vv for kk, vv in r.items() if kk != "episodes"}
                                         for r in v] for k, v in results.items()},
            "fixed_gaits": {g: {w: fixed[g][w] for w in ("held_out", "mixed")} for g in fixed},
            "tracks": n_tracks, "seed": seed}


def print_table(out: dict) -> None:
    print(f"\n{out['tracks']} held-out random tracks (seeds {out['seed']}..) and the mixed "
          "track; mean +- 95% interval over seeds")
    print(f"  {'arm':<46} {'seeds':>5}  {'held-out return':>17}  {'distance [m]':>13}  "
          f"{'CoT':>5}  {'stall/fall':>10}  {'mixed return':>14}")
    for arm, r in out["table"].items():
        m, h = r["held_out_return"]
        dm, _ = r["held_out_distance"]
        c, _ = r["held_out_cost_of_transport"]
        mm, mh = r["mixed_return"]
        hs = "" if math.isnan(h) else f"+-{h:.2f}"
        mhs = "" if math.isnan(mh) else f"+-{mh:.2f}"
        print(f"  {arm:<46} {r['seeds']:>5}  {m:>8.2f}{hs:<9}  {dm:>13.1f}  {c:>5.2f}  "
              f"{r['held_out_stalls']:>6}/{r['held_out_falls']:<3}  {mm:>7.2f}{mhs:<7}")


def plot(out: dict, path: Path) -> None:
    plt = pyplot()

    arms = list(out["table"])
    means = [out["table"][a]["held_out_return"][0] for a in arms]
    errs = [0 if math.isnan(out["table"][a]["held_out_return"][1]) else
            out["table"][a]["held_out_return"][1] for a in arms]
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.barh(range(len(arms)), means, xerr=errs, color="tab:blue", alpha=0.8)
    ax.set_yticks(range(len(arms)), arms, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("mean return on held-out random tracks (95% interval over seeds)")
    save_figure(fig, path)


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("run_dirs", type=Path, nargs="+",
                   help="run directories of train_sb3.py (with model.zip and config.json)")
    p.add_argument("--tracks", type=int, default=20,
                   help="held-out random tracks over all grounds")
    p.add_argument("--seed", type=int, default=100000,
                   help="seed of the first held-out track (track i: seed + i) and of the "
                        "mixed-track episode")
    p.add_argument("--json", type=Path, default=None, help="write the results here (JSON)")
    p.add_argument("--plot", type=Path, default=None,
                   help="write the bar chart of held-out returns here (.png)")
    a = p.parse_args(argv)
    missing = [str(d) for d in a.run_dirs if not (d / "model.zip").exists()]
    if missing:
        p.error(f"no model.zip in {missing} (train with experiments/train_sb3.py)")
    if a.tracks < 1:
        p.error(f"--tracks must be >= 1, got {a.tracks}")
    out = evaluate(a.run_dirs, a.tracks, a.seed)
    out["machine"] = machine()
    print_table(out)
    if a.json:
        write_json_atomic(a.json, out)
    if a.plot:
        plot(out, a.plot)
        print(f"wrote {a.plot}")
    return out


if __name__ == "__main__":
    main()
