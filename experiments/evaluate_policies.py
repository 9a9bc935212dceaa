"""Evaluate trained gait-choice policies, the baselines and the label ablations.

    python experiments/evaluate_policies.py RUN_DIRS... [--held-out 50] [--ood 20]
        [--seed 0] [--out results/rl_eval] [--json results/rl_eval.json]
        [--plot results/rl_eval.png]

Every policy plays the evaluation tracks of ``policy_eval.eval_tracks``: ``--held-out``
held-out random tracks, the mixed track, ``--ood`` out-of-distribution tracks.

- **Runs** (grouped by arm), deterministic; a ``label`` run also with its label ablated at
  test time: ``label held constant`` (the whole terrain part at its reset value: no label),
  ``label shuffled`` (each stride's terrain part drawn at random from the strides of the
  same run's unablated episode on that track: the same labels, at the wrong places) and
  ``label age removed`` (``label_age`` and ``since_steady`` held at their mean over the same
  run's unablated episode on that track: values the policy has seen, carrying no timing).
- **Baselines**: the two best fixed gaits of ``no_preview.py`` (the better on the held-out
  tracks is reported); the
  hand-written per-ground policy on the true ground under the body (no preview), and the same
  3 strides late; the hand-written label-driven policy (best gait for the held label). For
  runs on continuous actions the same with the per-ground best clocks of
  ``results/continuous_ceilings.json`` (``evaluate_continuous_baselines``).

Per arm: the mean over seeds of each seed's mean over tracks, with a 95% interval (Student t
over seeds), and the per-seed values; the gap closed between ``proprio`` and ``oracle``
with a 95% bootstrap interval over seeds. Each arm's and the baselines' evaluation is written
to ``--out`` (atomically) and reused when its configuration matches.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from functools import partial
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from experiments.gait_sweep import GAITS, best_on  # noqa: E402
from experiments.policy_eval import (  # noqa: E402
    HELD_OUT_TRACKS,
    OOD_TRACKS,
    FixedGait,
    LabelPolicy,
    LearnedPolicy,
    TruthPolicy,
    eval_tracks,
)
from experiments.policy_eval import play as play_policies  # noqa: E402
from rhex_gym.results_io import machine, pyplot, save_figure, write_json_atomic  # noqa: E402
from rhex_gym.world.grounds import GROUNDS  # noqa: E402
from wrappers.gym.observation import AGE_FIELDS, EXTRA_FIELDS  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SWEEP = ROOT / "results" / "gait_sweep.json"  # the steady cells of GAITS (v1's nine)
SWEEP_V2 = ROOT / "results" / "gait_sweep_v2.json"  # of all twelve library gaits
# the best held clock per ground in the continuous box (experiments/studies/
# continuous_ceilings.py): the continuous baselines' clocks
CEILINGS = ROOT / "results" / "continuous_ceilings.json"
SETS = ("held_out", "mixed", "ood")
METRICS = ("return", "distance", "cost_of_transport")
LAG = 3  # strides: the late per-ground baseline
# The fixed gaits tried as the best-fixed baseline: the best two of
# experiments/studies/no_preview.py on its 12 random tracks (results/no_preview.json: fast 36.45,
# allround 36.00; the next,
# short, 32.19). The slower gaits would take most of the evaluation's time to lose.
FIXED_CANDIDATES = ("fast", "allround")
# Student t quantiles t_0.975(df), df = seeds - 1 (df > 30: the normal's 1.96, within 4%)
T95 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
       2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
       2.060, 2.056, 2.052, 2.048, 2.045, 2.042)


def t95(df: int) -> float:
    return T95[df - 1] if df <= len(T95) else 1.96

ABLATIONS = ("label held constant", "label shuffled", "label age removed")
BOOTSTRAP = 10000


def interval(values: list[float]) -> tuple[float, float]:
    """(mean, 95% half-width) over seeds (Student t; nan for one value)."""
    v = np.asarray(values, float)
    if len(v) < 2:
        return float(v.mean()), math.nan
    return float(v.mean()), float(t95(len(v) - 1) * v.std(ddof=1) / math.sqrt(len(v)))


def finite(v) -> bool:
    """A number, not inf or nan (None: how a stored result writes them)."""
    return v is not None and math.isfinite(v)


def summarise(episodes: list[dict]) -> dict:
    """Per evaluation set: mean return and distance, the set's cost of transport (its energy
    over its distance, so that an episode that went nowhere weighs in), falls, stalls,
    episodes. A diverged episode (no finite distance) counts as 0 m."""
    out = {}
    for where in SETS:
        eps = [e for e in episodes if e["set"] == where]
        if not eps:
            continue
        dist = [e["distance"] if finite(e["distance"]) else 0.0 for e in eps]
        row = {"return": float(np.mean([e["return"] for e in eps])),
               "distance": float(np.mean(dist)),
               "cost_of_transport": float(sum(e["energy_per_weight"] for e in eps) / sum(dist))
               if sum(dist) > 0 else math.inf}
        row.update(falls=sum(e["fell"] for e in eps), stalls=sum(e["stalled"] for e in eps),
                   episodes=len(eps))
        out[where] = row
    return out


def fixed_candidates(gaits: list[str]) -> list[str]:
    """The fixed gaits the best-fixed-gait baseline tries: ``FIXED_CANDIDATES``, and any gait
    of ``gaits`` beyond the study's (v2's three, never measured on no_preview.py's tracks)."""
    return list(FIXED_CANDIDATES) + [g for g in gaits if g not in GAITS]


def sweep_of(gaits: list[str]) -> Path:
    """The ``gait_sweep`` cells file that holds ``gaits``."""
    return SWEEP if list(gaits) == list(GAITS) else SWEEP_V2


def best_gaits(gaits: list[str] | None = None) -> dict[str, int]:
    """Ground name -> index into ``gaits`` (default: the study's, ``GAITS``) of the best of
    them there (``gait_sweep`` steady cells)."""
    gaits = list(GAITS if gaits is None else gaits)
    path = sweep_of(gaits)
    cells = {(c["gait"], c["ground"]): c for c in json.loads(path.read_text())["cells"]}
    missing = sorted({g for g in gaits for gr in GROUNDS if (g, gr) not in cells})
    if missing:
        raise ValueError(f"{path} has no cells for gaits {missing}; make it with "
                         f"experiments/gait_sweep.py --gaits {' '.join(gaits)} --json FILE")
    return {g: gaits.index(best_on(cells, gaits, g)) for g in GROUNDS}


class ConstantTerrain:
    """Ablation: columns ``cols`` of the observation held at ``value`` (one row for all
    sub-envs, or one per sub-env)."""

    def __init__(self, cols: slice, value: np.ndarray):
        self.cols, self.value = cols, value

    def __call__(self, obs):
        obs = np.array(obs)
        obs[:, self.cols] = self.value
        return obs


class ShuffledTerrain:
    """Ablation: the terrain part (``cols``) of sub-env i drawn each stride from ``pools[i]``
    (the terrain parts of the unablated episode on track i)."""

    def __init__(self, cols: slice, pools: list[np.ndarray], seed: int):
        self.cols, self.pools, self.rng = cols, pools, np.random.default_rng(seed)

    def __call__(self, obs):
        obs = np.array(obs)
        for i, pool in enumerate(self.pools):
            obs[i, self.cols] = pool[self.rng.integers(len(pool))]
        return obs


class Recorder:
    """Records the terrain part of every observation a policy acts on."""

    def __init__(self, cols: slice):
        self.cols, self.rows = cols, []

    def __call__(self, obs):
        self.rows.append(np.array(obs[:, self.cols]))
        return obs

    def pools(self, episodes: list[dict]) -> list[np.ndarray]:
        stack = np.stack(self.rows)  # (steps, tracks, terrain fields)
        return [stack[:e["strides"], i] for i, e in enumerate(episodes)]


def terrain_layout(arm: str, **env_kwargs) -> tuple[int, int, np.ndarray, list[str]]:
    """(inner observation size, label slots, terrain part at reset, slot names) of an arm with
    a label wrapper (``env_kwargs``: e.g. ``action_mode``)."""
    from rhex_gym.bridge.arms import make_vec_arm

    env = make_vec_arm(arm, 1, track="uniform:15000", **env_kwargs)
    n_inner = env.env.single_observation_space.shape[0]
    out = n_inner, env.n_labels, env._empty.copy(), list(env.terrain_names)
    env.close()
    return out


def evaluate_arm(run_dirs: list[Path], tracks: list[tuple], seed: int,
                 max_strides: int | None = None, env: dict | None = None) -> list[dict]:
    """The runs of one arm (and, for ``label`` runs, their ablations) on ``tracks``, all in
    one vector env: a vector step costs about the same for 70 sub-envs as for 700. ``env``:
    more env arguments (``robot_variation``, ``sensor``: the shifted condition). Returns
    one dict per run: arm, run, policies (name -> episodes)."""
    from experiments.train_sb3 import load_batch_policy

    arms = {json.loads((d / "config.json").read_text())["arm"] for d in run_dirs}
    if len(arms) != 1:
        raise ValueError(f"evaluate_arm: runs of one arm, got arms {sorted(arms)}")
    arm = arms.pop()
    acts = [load_batch_policy(d) for d in run_dirs]
    mode = {**mode_kwargs(runs_action_mode(run_dirs)), **(env or {})}
    # the env of the runs' gaits and action mode
    play = partial(play_policies, gaits=runs_gaits(run_dirs), **mode)

    if arm != "label":
        played = play(arm, [LearnedPolicy(a) for a in acts], tracks, seed, max_strides)
        return [{"arm": arm, "run": d.name, "policies": {arm: eps}}
                for d, eps in zip(run_dirs, played, strict=True)]
    n_inner, n_labels, empty, _ = terrain_layout(arm, **mode)
    terrain = slice(n_inner, None)
    age = slice(n_inner + n_labels + len(EXTRA_FIELDS),
                n_inner + n_labels + len(EXTRA_FIELDS) + len(AGE_FIELDS))
    recorders = [Recorder(terrain) for _ in acts]
    first = play(arm, [LearnedPolicy(a, r) for a, r in zip(acts, recorders, strict=True)] +
                 [LearnedPolicy(a, ConstantTerrain(terrain, empty)) for a in acts],
                 tracks, seed, max_strides)
    normal, constant = first[:len(acts)], first[len(acts):]
    pools = [r.pools(eps) for r, eps in zip(recorders, normal, strict=True)]
    mean_age = [np.array([p[:, age.start - n_inner:age.stop - n_inner].mean(axis=0)
                          for p in run_pools], np.float32) for run_pools in pools]
    second = play(arm, [LearnedPolicy(a, ShuffledTerrain(terrain, ps, seed))
                        for a, ps in zip(acts, pools, strict=True)] +
                  [LearnedPolicy(a, ConstantTerrain(age, m))
                   for a, m in zip(acts, mean_age, strict=True)], tracks, seed, max_strides)
    shuffled, no_age = second[:len(acts)], second[len(acts):]
    return [{"arm": arm, "run": d.name,
             "policies": {"label": normal[i], "label held constant": constant[i],
                          "label shuffled": shuffled[i], "label age removed": no_age[i]}}
            for i, d in enumerate(run_dirs)]


def evaluate_baselines(tracks: list[tuple], seed: int, max_strides: int | None = None,
                       gaits: list[str] | None = None) -> dict:
    """The candidate fixed gaits (``FIXED_CANDIDATES``: the best two of ``no_preview.py`` on
    its own random tracks; the better on the held-out tracks is reported), the per-ground
    policy on the true ground (now and ``LAG`` strides late) and the label-driven policy,
    each choosing among ``gaits`` (default: the study's, ``GAITS``)."""
    gait_names = list(GAITS if gaits is None else gaits)
    play = partial(play_policies, gaits=gait_names)
    best = best_gaits(gait_names)
    fixed_ids = [gait_names.index(g) for g in fixed_candidates(gait_names)]
    fixed = play("proprio", [FixedGait(i) for i in fixed_ids] +
                 [TruthPolicy(best), TruthPolicy(best, LAG)], tracks, seed, max_strides)
    means = [np.mean([e["return"] for e in eps if e["set"] == "held_out"])
             for eps in fixed[:len(fixed_ids)]]
    best_fixed = fixed_ids[int(np.argmax(means))]
    n_inner, n_labels, _, names = terrain_layout("label")
    label = play("label", [LabelPolicy(best, names, slice(n_inner, n_inner + n_labels),
                                       best_fixed)], tracks, seed, max_strides)[0]
    policies = {f"fixed {gait_names[i]}": eps for i, eps in zip(fixed_ids, fixed, strict=False)}
    fixed_name = gait_names[best_fixed]
    policies.update({
        f"baseline: best fixed gait ({fixed_name})": policies[f"fixed {fixed_name}"],
        "baseline: per-ground best gait, true ground": fixed[len(fixed_ids)],
        f"baseline: per-ground best gait, true ground {LAG} strides late":
            fixed[len(fixed_ids) + 1],
        "baseline: per-ground best gait for the label": label})
    return {"policies": policies,
            "best_gait_per_ground": {g: gait_names[i] for g, i in best.items()}}


SHIFT_KEYS = ("robot_variation", "sensor")  # the env arguments of a shifted condition


def mode_kwargs(action_mode: str) -> dict:
    """The env arguments of an action mode ({} for the discrete default)."""
    return {} if action_mode == "discrete" else {"action_mode": action_mode}


def ceiling_clocks(path: Path = CEILINGS) -> dict[str, np.ndarray]:
    """Ground -> the best held clock of the box there, in action units (``path``: the output
    of ``experiments/studies/continuous_ceilings.py``)."""
    if not path.exists():
        raise FileNotFoundError(f"{path}: the continuous baselines need the ceilings; make "
                                "them with experiments/studies/continuous_ceilings.py --json "
                                f"{path}")
    return {g: np.asarray(v, np.float32)
            for g, v in json.loads(path.read_text())["clock_actions"].items()}


def evaluate_continuous_baselines(tracks: list[tuple], seed: int,
                                  max_strides: int | None = None,
                                  path: Path = CEILINGS, env: dict | None = None) -> dict:
    """The continuous task's baselines, from the per-ground best clocks (``ceiling_clocks``):
    each ground's clock held on every track (the better on the held-out tracks is the best
    fixed clock), the true-ground player of the clocks (now and ``LAG`` strides late), and
    the label-driven player (the clock of the held label's ground); ``env``: more env
    arguments (the shifted condition)."""
    clocks = ceiling_clocks(path)
    names = list(clocks)
    play = partial(play_policies, action_mode="continuous", **(env or {}))
    fixed = play("proprio", [FixedGait(clocks[g]) for g in names] +
                 [TruthPolicy(clocks), TruthPolicy(clocks, LAG)], tracks, seed, max_strides)
    means = [np.mean([e["return"] for e in eps if e["set"] == "held_out"])
             for eps in fixed[:len(names)]]
    best = names[int(np.argmax(means))]
    n_inner, n_labels, _, slots = terrain_layout("label", action_mode="continuous")
    label = play("label", [LabelPolicy(clocks, slots, slice(n_inner, n_inner + n_labels),
                                       clocks[best])], tracks, seed, max_strides)[0]
    policies = {f"fixed {g}'s clock": eps for g, eps in zip(names, fixed, strict=False)}
    policies.update({
        f"baseline: best fixed clock ({best}'s)": policies[f"fixed {best}'s clock"],
        "baseline: per-ground best clock, true ground": fixed[len(names)],
        f"baseline: per-ground best clock, true ground {LAG} strides late": fixed[len(names) + 1],
        "baseline: per-ground best clock for the label": label})
    return {"policies": policies, "best_gait_per_ground": {g: [float(v) for v in c]
                                                           for g, c in clocks.items()}}


def cached(path: Path, config: dict, compute) -> dict:
    """``compute()``'s result, stored at ``path`` with ``config``; reused when it matches."""
    if path.exists():
        old = json.loads(path.read_text())
        if old.get("config") == config:
            return old
    out = {**compute(), "config": config}
    write_json_atomic(path, out)
    return out


def eval_config(held_out: int, ood: int, seed: int, max_strides: int | None = None,
                gaits: list[str] | None = None, action_mode: str = "discrete",
                env: dict | None = None) -> dict:
    """What an evaluation depends on (a stored one is reused only when this matches);
    ``gaits``: the baselines' gait set when not the study's (``GAITS``); ``action_mode``
    recorded when continuous; ``env``: the shifted condition's env arguments
    (``robot_variation``, ``sensor``), recorded when given."""
    out = {"held_out": held_out, "ood": ood, "seed": seed, "max_strides": max_strides}
    if gaits is not None and list(gaits) != list(GAITS):
        out["gaits"] = list(gaits)
    if action_mode != "discrete":
        out["action_mode"] = action_mode
    if env:
        out["env"] = dict(env)
    return out


def clock_model_hash() -> str:
    """The shipped clock model's hash: what labels a continuous env's strides."""
    from wrappers.core.clock_model import SHIPPED_CLOCK_MODEL

    return file_hash(SHIPPED_CLOCK_MODEL)


def file_hash(path: Path) -> str:
    import hashlib

    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def arm_evaluation(run_dirs: list[Path], out: Path, config: dict) -> list[dict]:
    """Evaluate one arm's runs (or reuse the stored evaluation in ``out``: same tracks, seeds
    and model files)."""
    tracks = eval_tracks(config["held_out"], config["ood"])
    arm = json.loads((run_dirs[0] / "config.json").read_text())["arm"]
    key = {**config, "runs": [d.name for d in run_dirs],
           "model_sha256": [file_hash(d / "model.zip") for d in run_dirs]}
    if config.get("action_mode") == "continuous":  # the label arm's clock model labels too
        key["clock_model_sha256"] = clock_model_hash()
    return cached(out / f"{arm}.json", key, lambda: {"runs": evaluate_arm(
        run_dirs, tracks, config["seed"], config["max_strides"], config.get("env"))})["runs"]


def baselines_evaluation(out: Path, config: dict) -> dict:
    """The baselines' evaluation (or its stored copy: same tracks, seeds, gait sweep and
    library)."""
    tracks = eval_tracks(config["held_out"], config["ood"])
    if config.get("action_mode") == "continuous":
        key = {**config, "ceilings_sha256": file_hash(CEILINGS) if CEILINGS.exists() else None,
               "clock_model_sha256": clock_model_hash()}
        return cached(out / "baselines.json", key, lambda: evaluate_continuous_baselines(
            tracks, config["seed"], config["max_strides"], env=config.get("env")))
    gaits = config.get("gaits", GAITS)
    key = {**config, "gaits": gaits, "gait_sweep_sha256": file_hash(sweep_of(gaits))}
    if list(gaits) != list(GAITS):  # absent for the study's gaits: their stored key
        key["fixed_candidates"] = fixed_candidates(gaits)
    return cached(out / "baselines.json", key,
                  lambda: evaluate_baselines(tracks, config["seed"], config["max_strides"],
                                             gaits))


def gap_closed(arm: list[float], low: list[float], high: list[float], seed: int = 0) -> dict:
    """(arm - low) / (high - low) of the seed means, with a 95% bootstrap interval (seeds
    of each arm resampled independently)."""
    rng = np.random.default_rng(seed)
    a, lo, hi = (np.asarray(v, float) for v in (arm, low, high))

    def ratio(x, y, z):
        return (x.mean(axis=-1) - y.mean(axis=-1)) / (z.mean(axis=-1) - y.mean(axis=-1))

    boot = ratio(*(v[rng.integers(len(v), size=(BOOTSTRAP, len(v)))] for v in (a, lo, hi)))
    boot = boot[np.isfinite(boot)]
    ends = [float(np.percentile(boot, q)) for q in (2.5, 97.5)] if len(boot) else \
        [math.nan, math.nan]
    return {"gap_closed": float(ratio(a, lo, hi)), "interval": ends}


def aggregate(runs: list[dict], baselines: dict) -> dict:
    """The table: per arm (runs grouped, ablations as their own rows) and per baseline."""
    per_arm: dict[str, list] = {}
    for r in runs:
        for name, eps in r["policies"].items():
            per_arm.setdefault(name, []).append((r["run"], summarise(eps)))
    for name, eps in baselines["policies"].items():
        if name.startswith("baseline"):
            per_arm[name] = [("baseline", summarise(eps))]
    table = {}
    for name, rows in per_arm.items():
        entry = {"seeds": len(rows), "runs": [run for run, _ in rows]}
        for where in SETS:
            for metric in METRICS:
                vals = [s[where][metric] for _, s in rows]
                entry[f"{where}_{metric}"] = {"mean_interval": interval(vals), "per_seed": vals}
            entry[f"{where}_falls"] = sum(s[where]["falls"] for _, s in rows)
            entry[f"{where}_stalls"] = sum(s[where]["stalls"] for _, s in rows)
            entry[f"{where}_episodes"] = sum(s[where]["episodes"] for _, s in rows)
        table[name] = entry
    gaps = {}
    if "proprio" in table and "oracle" in table:
        for where in SETS:
            low = table["proprio"][f"{where}_return"]["per_seed"]
            high = table["oracle"][f"{where}_return"]["per_seed"]
            # with oracle <= proprio there is no gap to close: the ratio is not defined
            defined = bool(np.mean(high) > np.mean(low))
            gaps[where] = {name: {**gap_closed(e[f"{where}_return"]["per_seed"], low, high),
                                  "defined": defined, "oracle_minus_proprio": float(
                                      np.mean(high) - np.mean(low))}
                           for name, e in table.items()}
    drops = {}
    for r in runs:
        if "label" not in r["policies"] or r["arm"] != "label":
            continue
        base = summarise(r["policies"]["label"])
        for name in ABLATIONS:
            ablated = summarise(r["policies"][name])
            for where in SETS:
                drops.setdefault(name, {}).setdefault(where, []).append(
                    base[where]["return"] - ablated[where]["return"])
    ablation_drop = {name: {where: {"mean_interval": interval(v), "per_seed": v}
                            for where, v in sets.items()} for name, sets in drops.items()}
    return {"table": table, "gap_closed": gaps, "ablation_drop": ablation_drop,
            "fixed_gaits": {n: summarise(e) for n, e in baselines["policies"].items()
                            if n.startswith("fixed ")},
            "best_gait_per_ground": baselines["best_gait_per_ground"]}


def print_table(out: dict) -> None:
    cfg = out["config"]
    print(f"\n{cfg['held_out']} held-out random tracks, the mixed track, {cfg['ood']} "
          "out-of-distribution tracks; mean +- 95% interval over seeds")
    print(f"  {'policy':<58} {'seeds':>5}  {'held-out':>14}  {'gap closed':>10}  "
          f"{'mixed':>14}  {'ood':>14}  {'stall/fall':>10}")
    gaps = out["gap_closed"].get("held_out", {})

    def cell(e, where):
        m, h = e[f"{where}_return"]["mean_interval"]
        return f"{m:7.2f}" + ("" if math.isnan(h) else f"+-{h:<5.2f}")

    for name, e in out["table"].items():
        g = gaps.get(name, {}).get("gap_closed", math.nan)
        print(f"  {name:<58} {e['seeds']:>5}  {cell(e, 'held_out'):>14}  {g:>10.2f}  "
              f"{cell(e, 'mixed'):>14}  {cell(e, 'ood'):>14}  "
              f"{e['held_out_stalls']:>6}/{e['held_out_falls']:<3}")


def markdown_table(out: dict) -> str:
    """The evaluation table in markdown: per policy, per set the mean return +- 95% interval
    (with the per-seed values on held-out tracks), the gap closed, distance, cost of transport,
    stalls and falls."""
    gaps = out["gap_closed"].get("held_out", {})
    lines = ["| policy | seeds | held-out return | per seed | gap closed [95%] | mixed | "
             "out-of-distribution | held-out distance [m] | CoT | stalls / falls |",
             "|---|---|---|---|---|---|---|---|---|---|"]

    def mi(e, key, digits=2):
        m, h = e[key]["mean_interval"]
        return f"{m:.{digits}f}" + ("" if math.isnan(h) else f" +- {h:.{digits}f}")

    for name, e in out["table"].items():
        g = gaps.get(name)
        gap = "" if g is None or name in ("proprio", "oracle") else \
            "n/a (oracle <= proprio)" if not g["defined"] else \
            f"{g['gap_closed']:.2f} [{g['interval'][0]:.2f}, {g['interval'][1]:.2f}]"
        seeds = ", ".join(f"{v:.1f}" for v in e["held_out_return"]["per_seed"]) \
            if e["seeds"] > 1 else ""
        stalls = sum(e[f"{w}_stalls"] for w in SETS)
        falls = sum(e[f"{w}_falls"] for w in SETS)
        lines.append(f"| {name} | {e['seeds']} | {mi(e, 'held_out_return')} | {seeds} | {gap} | "
                     f"{mi(e, 'mixed_return')} | {mi(e, 'ood_return')} | "
                     f"{mi(e, 'held_out_distance', 1)} | {mi(e, 'held_out_cost_of_transport')} | "
                     f"{stalls} / {falls} |")
    if out.get("ablation_drop"):
        lines += ["", "Return lost when the `label` policy's label is ablated (label minus "
                  "ablated, paired by run; mean +- 95% interval over seeds):", "",
                  "| ablation | held-out | mixed | out-of-distribution |", "|---|---|---|---|"]
        for name, sets in out["ablation_drop"].items():
            cells = []
            for where in SETS:
                m, h = sets[where]["mean_interval"]
                cells.append(f"{m:.2f}" + ("" if math.isnan(h) else f" +- {h:.2f}"))
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot(out: dict, path: Path) -> None:
    plt = pyplot()
    names = list(out["table"])
    fig, axes = plt.subplots(1, len(SETS), figsize=(13, 0.35 * len(names) + 1.5), sharey=True)
    for ax, where in zip(axes, SETS, strict=True):
        m = [out["table"][n][f"{where}_return"]["mean_interval"][0] for n in names]
        h = [out["table"][n][f"{where}_return"]["mean_interval"][1] for n in names]
        ax.barh(range(len(names)), m, xerr=[0 if math.isnan(v) else v for v in h],
                color=["tab:gray" if n.startswith("baseline") else "tab:blue" for n in names])
        for y, n in enumerate(names):
            ax.plot(out["table"][n][f"{where}_return"]["per_seed"], [y] * out["table"][n]["seeds"],
                    "k.", ms=3)
        ax.set_title(where.replace("_", "-"))
        ax.set_xlabel("mean return per track")
    axes[0].set_yticks(range(len(names)), names, fontsize=7)
    axes[0].invert_yaxis()
    save_figure(fig, path)


def runs_gaits(run_dirs: list[Path]) -> list[str]:
    """The one gait set of ``run_dirs`` (``train_sb3.run_gaits``); runs of two sets refused:
    their returns, and the baselines beside them, would not be of the same action space."""
    from experiments.train_sb3 import run_gaits

    sets = {tuple(run_gaits(json.loads((d / "config.json").read_text()))) for d in run_dirs}
    if len(sets) != 1:
        raise ValueError(f"runs of one gait set only, got {len(sets)}: {sorted(sets)}")
    return list(sets.pop())


def runs_action_mode(run_dirs: list[Path]) -> str:
    """The one action mode of ``run_dirs`` ("discrete" or "continuous"); runs of both are
    refused, as runs of two gait sets are."""
    modes = {json.loads((d / "config.json").read_text()).get("env", {}).get(
        "action_mode", "discrete") for d in run_dirs}
    if len(modes) != 1:
        raise ValueError(f"runs of one action mode only, got {sorted(modes)}")
    return modes.pop()


def runs_shift(run_dirs: list[Path]) -> dict:
    """The one training condition of ``run_dirs``: their ``robot_variation`` and ``sensor``
    env arguments ({} for the nominal one); runs of two conditions are refused."""
    shifts = {json.dumps({k: v for k, v in json.loads((d / "config.json").read_text()).get(
        "env", {}).items() if k in SHIFT_KEYS and v is not None}, sort_keys=True)
        for d in run_dirs}
    if len(shifts) != 1:
        raise ValueError(f"runs of one condition only (robot_variation, sensor), got "
                         f"{sorted(shifts)}")
    return json.loads(shifts.pop())


def evaluate(run_dirs: list[Path], out: Path, config: dict) -> dict:
    """Every run's arm and the baselines, with the runs' gait set (``runs_gaits``), action
    mode (``runs_action_mode``) and condition (``runs_shift``)."""
    config = {**config, **eval_config(config["held_out"], config["ood"], config["seed"],
                                      config["max_strides"], runs_gaits(run_dirs),
                                      runs_action_mode(run_dirs), runs_shift(run_dirs))}
    by_arm: dict[str, list[Path]] = {}
    for d in run_dirs:
        by_arm.setdefault(json.loads((d / "config.json").read_text())["arm"], []).append(d)
    runs = [r for dirs in by_arm.values() for r in arm_evaluation(dirs, out, config)]
    return finish(runs, baselines_evaluation(out, config), config)


def finish(runs: list[dict], baselines: dict, config: dict) -> dict:
    result = {**aggregate(runs, baselines), "config": config, "machine": machine()}
    print_table(result)
    return result


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("run_dirs", type=Path, nargs="+",
                   help="run directories of train_sb3.py (with model.zip and config.json)")
    p.add_argument("--held-out", type=int, default=HELD_OUT_TRACKS,
                   help="held-out random tracks (seeds 2^30 + k)")
    p.add_argument("--ood", type=int, default=OOD_TRACKS,
                   help="out-of-distribution tracks (seeds 2^31 + k)")
    p.add_argument("--seed", type=int, default=0, help="seed of the evaluation episodes")
    p.add_argument("--out", type=Path, default=ROOT / "results" / "rl_eval",
                   help="directory of the per-run evaluations (reused when they match)")
    p.add_argument("--json", type=Path, default=None, help="write the table here (JSON)")
    p.add_argument("--plot", type=Path, default=None, help="write the bar chart here (.png)")
    a = p.parse_args(argv)
    missing = [str(d) for d in a.run_dirs if not (d / "model.zip").exists()]
    if missing:
        p.error(f"no model.zip in {missing} (train with experiments/train_sb3.py)")
    if a.held_out < 1 or a.ood < 1 or a.seed < 0:
        p.error(f"--held-out and --ood must be >= 1, --seed >= 0, got {a.held_out}, {a.ood}, "
                f"{a.seed}")
    try:
        result = evaluate(a.run_dirs, a.out, eval_config(a.held_out, a.ood, a.seed))
    except ValueError as e:
        p.error(str(e))
    if a.json:
        write_json_atomic(a.json, result)
    if a.plot:
        plot(result, a.plot)
        print(f"wrote {a.plot}")
    return result


if __name__ == "__main__":
    main()
