"""The terrain label under stochastic continuous policies (issue 34): how often it is right.

    python experiments/studies/continuous_label.py [--policies 20] [--seed 777]
        [--conditions nominal sensor varied both] [--model FILE]
        [--json results/continuous_label.json]

A user's setup: ``TerrainLabelObservation(gym.make("BipedRHex-v2", action_mode="continuous",
track=...))`` with its defaults (the shipped clock model, ``wrappers.core.clock_model``). Each
policy is a Gaussian around a mean clock: a new action every stride, mean + sigma N(0, 1),
clipped to the box. Policy families (``POLICIES``): the issue's (mean uniform in
[-0.6, 0.6]^4, sigma 0.1), wider means ([-1, 1]^4), more noise (sigma 0.2), a mean
that drifts (a random walk of 0.05 per stride), and a clock from the whole box held for the
walk (``held``: today's table path labels its steady strides). Tracks: ``mixed`` (env seeds from
9000000 + i), ``random`` (held-out track seeds, ``track.heldout_track_seed``) and
mixed-like tracks (the eight grounds in a random order, 6-8 m each, drawn from --seed).
None of these are the training episodes (``rhex_gym.bridge.clock_model_data``: their own
tracks, env seeds seed * 100003 + i, 100003 on for the shipped model's seed 1, and
100103003 on for its validation). Conditions: nominal, ``sensor="default"``, ``robot_variation=
"default"``, both.

A stride counts from the 3rd stride on each ground (``info["ground"]``, the ground under the
body at the stride's end; strides on the previous ground are not counted); it is right when
``info["terrain_label"]["name"] == info["ground"]``. Reported: the share right per
condition, track and policy family; per ground; the confusion; the share right by region of
the clock box (each action component in 4 bins) where it loses; and, with ``--ood``, the
share of strides labelled "unknown" (``unknown=True``) on grounds outside the model's range
(100000 and 3000 N/m, as ``experiments/studies/unknown_ground.py``) and on the mixed track.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import rhex_gym  # noqa: E402, F401
from rhex_gym.results_io import machine, write_json_atomic  # noqa: E402
from rhex_gym.world.grounds import GROUNDS, ground_segment  # noqa: E402
from rhex_gym.world.track import Segment, Track, heldout_track_seed  # noqa: E402
from wrappers import TerrainLabelObservation  # noqa: E402

CONDITIONS = {"nominal": {}, "sensor": {"sensor": "default"},
              "varied": {"robot_variation": "default"},
              "both": {"sensor": "default", "robot_variation": "default"}}
POLICIES = {"issue": (0.6, 0.1, 0.0), "wide": (1.0, 0.1, 0.0), "noisy": (0.6, 0.2, 0.0),
            "drift": (0.6, 0.1, 0.05), "held": (1.0, 0.0, 0.0)}
# (mean spread, sigma, drift per stride); "held": one clock from the whole box per walk
OOD = {"k100000": 100000.0, "k3000": 3000.0}
ENV_SEED0 = 9_000_000
MAX_STRIDES = 600


def mixlike_track(rng: np.random.Generator) -> Track:
    """The eight grounds in a random order, 6-8 m each (like ``mixed``)."""
    names = list(rng.permutation(list(GROUNDS)))
    return Track([ground_segment(n, float(rng.uniform(6.0, 8.0))) for n in names])


def walk(env, policy: tuple, rng: np.random.Generator, seed: int, options=None) -> dict:
    """One episode of a Gaussian policy (``POLICIES``): per stride the truth, the label, its
    source, the clock-model probability, the action, the count on the ground."""
    spread, sigma, drift = policy
    mean = rng.uniform(-spread, spread, 4)
    env.reset(seed=seed, options=options)
    rows = {k: [] for k in ("truth", "name", "source", "on_ground", "action", "p",
                            "stride_name")}
    last, count = None, 0
    t0 = time.perf_counter()
    for _ in range(MAX_STRIDES):
        if drift:
            mean = np.clip(mean + drift * rng.standard_normal(4), -spread, spread)
        a = np.clip(mean + sigma * rng.standard_normal(4), -1.0, 1.0).astype(np.float32)
        _, _, term, trunc, info = env.step(a)
        g = info["ground"]
        count = count + 1 if g == last else 1
        last = g
        lab = info["terrain_label"]
        rows["truth"].append(g)
        rows["name"].append(lab["name"])
        rows["source"].append(lab.get("source", ""))
        rows["on_ground"].append(count)
        rows["action"].append(a.astype(float))
        rows["p"].append(lab.get("clock_model", {}).get("p", np.nan))
        rows["stride_name"].append(lab.get("clock_model", {}).get("stride_name", ""))
        if term or trunc:
            break
    rows["seconds"] = time.perf_counter() - t0
    return rows


def summarise(walks: list[dict], from_stride: int = 3) -> dict:
    truth = np.concatenate([w["truth"] for w in walks])
    name = np.concatenate([w["name"] for w in walks])
    on = np.concatenate([w["on_ground"] for w in walks])
    act = np.concatenate([np.array(w["action"]).reshape(-1, 4) for w in walks])
    stride_name = np.concatenate([w["stride_name"] for w in walks])
    source = np.concatenate([w["source"] for w in walks])
    keep = on >= from_stride
    right = (truth == name)[keep]
    t, n, a = truth[keep], name[keep], act[keep]
    net_right = (truth == stride_name)[keep]
    per_ground = {g: {"n": int((t == g).sum()),
                      "right": float(right[t == g].mean()) if (t == g).any() else None}
                  for g in GROUNDS if (t == g).any()}
    confusion = {}
    for g in per_ground:
        vals, counts = np.unique(n[t == g], return_counts=True)
        confusion[g] = {str(v if v else "(none)"): int(c) for v, c in zip(vals, counts,
                                                                            strict=True)}
    by_ground_box = {g: box_map(a[t == g], right[t == g]) for g, v in per_ground.items()
                     if v["right"] is not None and v["right"] < 0.99}
    vals, counts = np.unique(source[keep], return_counts=True)
    return {"n": int(keep.sum()), "right": float(right.mean()) if keep.any() else None,
            "net_alone_right": float(net_right.mean()) if keep.any() else None,
            "strides_without_label": int((n == "").sum()), "per_ground": per_ground,
            "sources": {str(v): int(c) for v, c in zip(vals, counts, strict=True)},
            "confusion": confusion, "by_box": box_map(a, right),
            "by_box_of_grounds_below_99": by_ground_box}


def box_map(a: np.ndarray, right: np.ndarray, bins: int = 4) -> dict:
    """The share right per bin of each action component (``bins`` equal bins of [-1, 1])."""
    edges = np.linspace(-1, 1, bins + 1)
    out = {}
    for j, field in enumerate(("period", "duty", "sweep", "offset")):
        b = np.clip(np.digitize(a[:, j], edges) - 1, 0, bins - 1)
        out[field] = [{"bin": [float(edges[i]), float(edges[i + 1])],
                       "n": int((b == i).sum()),
                       "right": float(right[b == i].mean()) if (b == i).any() else None}
                      for i in range(bins)]
    return out


def make_env(track, cond: dict, model, unknown: bool = False):
    env = gym.make("rhex_gym:BipedRHex-v2", action_mode="continuous", track=track, **cond)
    kw = {} if model is None else {"clock_model": model}
    return TerrainLabelObservation(env, unknown=unknown, **kw)


def run(policies: int, seed: int, conditions: list[str], model, families: list[str],
        ood: bool) -> dict:
    out: dict = {"policies": policies, "seed": seed, "machine": machine(), "results": {}}
    rng = np.random.default_rng(seed)
    track_rng = np.random.default_rng(seed + 1)
    mixlike = [mixlike_track(track_rng) for _ in range(policies)]
    cell = 0
    for cname in conditions:
        cond = CONDITIONS[cname]
        for fam in families:
            for track in ("mixed", "random", "mixlike"):
                cell += 1
                walks = []
                env = make_env("mixed" if track == "mixed" else "random", cond, model) \
                    if track != "mixlike" else None
                for i in range(policies):
                    s = ENV_SEED0 + 10000 * cell + i
                    if track == "mixlike":
                        e = make_env(mixlike[i], cond, model)
                        walks.append(walk(e, POLICIES[fam], rng, s))
                    else:
                        opts = {"track_seed": heldout_track_seed(i)} if track == "random" \
                            else None
                        walks.append(walk(env, POLICIES[fam], rng, s, opts))
                res = summarise(walks)
                res["strides_per_second"] = sum(len(w["truth"]) for w in walks) / sum(
                    w["seconds"] for w in walks)
                out["results"][f"{cname}/{fam}/{track}"] = res
                print(f"{cname:8s} {fam:6s} {track:8s}: {100 * res['right']:.2f}% right of "
                      f"{res['n']} strides (3rd on; net alone "
                      f"{100 * res['net_alone_right']:.1f}%); no label "
                      f"{res['strides_without_label']}; "
                      + ", ".join(f"{g} {100 * v['right']:.0f}" for g, v in
                                  res["per_ground"].items()), flush=True)
    if ood:
        out["unknown"] = ood_figures(policies, seed, model, rng)
    return out


def ood_figures(policies: int, seed: int, model, rng) -> dict:
    """Share of strides (3rd on) labelled unknown with ``unknown=True``: on each OOD ground
    (a uniform track of it) and on the mixed track (in range: should be few)."""
    res = {}
    for cname, fam in (("nominal", "issue"), ("sensor", "issue"), ("nominal", "held"),
                       ("sensor", "held")):
        cond = CONDITIONS[cname]
        for gname, k in list(OOD.items()) + [("mixed", None)]:
            track = "mixed" if k is None else Track([Segment(200.0, k)])
            env = make_env(track, cond, model, unknown=True)
            walks = [walk(env, POLICIES[fam], rng, ENV_SEED0 + 500 + i)
                     for i in range(policies)]
            name = np.concatenate([w["name"] for w in walks])
            on = np.concatenate([w["on_ground"] for w in walks])
            keep = on >= 3
            frac = float((name[keep] == "unknown").mean())
            vals, counts = np.unique(name[keep], return_counts=True)
            key = f"{cname}/{fam}/{gname}"
            res[key] = {"n": int(keep.sum()), "unknown": frac,
                        "labels": {str(v): int(c) for v, c in zip(vals, counts, strict=True)}}
            print(f"unknown=True {cname:8s} {fam:6s} {gname:8s}: {100 * frac:.1f}% unknown of "
                  f"{keep.sum()} strides; labels {res[key]['labels']}", flush=True)
    return res


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--policies", type=int, default=20, help="policies (episodes) per cell")
    p.add_argument("--seed", type=int, default=777, help="seed of the policies and tracks")
    p.add_argument("--conditions", nargs="+", default=list(CONDITIONS),
                   choices=list(CONDITIONS))
    p.add_argument("--families", nargs="+", default=list(POLICIES), choices=list(POLICIES))
    p.add_argument("--model", type=Path, default=None,
                   help="clock model file (default: the shipped one)")
    p.add_argument("--ood", action="store_true", help="also the unknown figures")
    p.add_argument("--json", type=Path, default=Path("results/continuous_label.json"))
    a = p.parse_args(argv)
    if a.policies < 1:
        p.error(f"--policies must be >= 1, got {a.policies}")
    out = run(a.policies, a.seed, a.conditions, a.model, a.families, a.ood)
    out["config"] = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(a).items()}
    write_json_atomic(a.json, out)
    print(f"wrote {a.json}")
    return out


if __name__ == "__main__":
    main()
