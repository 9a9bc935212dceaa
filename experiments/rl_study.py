"""The gait-adaptation study on Ray: every arm x seed trained and evaluated, then the table.

    python experiments/rl_study.py [--arms ...] [--seeds 0 1 2 3 4] [--timesteps 163840]
        [--local | --address ADDR] [--runs runs] [--results results]
        [--action-mode discrete|continuous] [--algo ppo|sac]
        [--robot-variation default] [--sensor default]

``--action-mode continuous`` trains every arm on the continuous clock (``--algo ppo``: a
Gaussian policy; ``sac``) and evaluates it beside the continuous baselines (the per-ground
best clocks of ``results/continuous_ceilings.json``: fixed, true ground, label-driven).

Every (arm, seed) training is a Ray task (a new local Ray instance on this machine,
``--address`` for a cluster, e.g. ``auto``), and so is every arm's evaluation and the
baselines' (``evaluate_policies.py``).
``--local`` runs the same functions one after the other in this process, without Ray; for the
same seeds both give the same results (the learner runs on one torch thread in both).
Resumable: a training resumes from its newest checkpoint (``train_sb3.py --resume``), a
finished one is skipped, and a stored evaluation whose configuration matches is reused, so
the same command continues an interrupted study. Progress is printed as tasks start and end.

Writes (atomically): ``RESULTS/rl_runs/<arm>-s<seed>.json`` (run summary) and
``.curve.csv`` (learning curve), ``RESULTS/rl_eval/`` (per-run evaluations),
``RESULTS/rl_eval.json`` (the table; in markdown ``rl_eval.md``), ``RESULTS/rl_eval.png``,
``RESULTS/rl_curves.png``.
Ray is an optional extra: ``pip install -e ".[cluster]"``. On a cluster, RUNS and RESULTS
must be on a filesystem every node sees (tasks write there).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from experiments.evaluate_policies import (  # noqa: E402
    SHIFT_KEYS,
    arm_evaluation,
    baselines_evaluation,
    eval_config,
    finish,
    markdown_table,
    plot,
)
from experiments.policy_eval import HELD_OUT_TRACKS, OOD_TRACKS  # noqa: E402
from experiments.rl_curves import budget_check, plot_curves  # noqa: E402
from rhex_gym.bridge.arms import ARMS  # noqa: E402
from rhex_gym.results_io import write_json_atomic, write_text_atomic  # noqa: E402

# The study's PPO: 512 sub-envs x 8 strides per rollout, minibatches of 256, gamma 0.95
# (a 20-stride horizon: a gait's effect on the gait after it lasts a few strides, and the
# shortest segment of the random preset, 3 m, is about 12 strides); docs/rl_study.md.
STUDY_PPO = {"n_envs": 512, "n_steps": 8, "batch_size": 256, "gamma": 0.95}
EVAL_CPUS = 0.5  # Ray CPUs of an evaluation task (run_ray)
TORCH_THREADS = 1  # the learner's threads, in Ray and local runs alike: the same numbers


def log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", flush=True)


def run_name(arm: str, seed: int) -> str:
    return f"{arm}-s{seed}"


SAC_KEYS = ("batch_size", "gamma", "train_freq", "gradient_steps")  # a SAC run's settings


def finished_summary(out: Path, cfg: dict) -> dict | None:
    """A finished run's summary (its model has at least the budget's timesteps), else None;
    a run made with other PPO (or SAC) settings is refused."""
    path = out / "train_summary.json"
    if not ((out / "model.zip").exists() and path.exists()):
        return None
    summary = json.loads(path.read_text())
    algo = cfg.get("algo", "ppo")
    keys = ("n_steps", "batch_size", "gamma") if algo == "ppo" else SAC_KEYS
    trained = summary.get("env", {})
    made = {"n_envs": summary.get("n_envs"), "algo": summary.get("algo", "ppo"),
            "action_mode": trained.get("action_mode", "discrete"),
            "shift": {k: trained[k] for k in SHIFT_KEYS if trained.get(k) is not None},
            **{k: summary.get(algo, {}).get(k) for k in keys}}
    want = {"algo": algo, "action_mode": cfg.get("action_mode", "discrete"),
            "shift": cfg.get("env", {}),
            **{k: cfg[k] for k in made if k not in ("algo", "action_mode", "shift")}}
    if made != want:
        raise ValueError(f"{out}: trained with {made}, the study asks for {want}; use another "
                         "--runs directory")
    # PPO ends on a whole rollout, so a run may end a little past the budget
    return summary if summary.get("timesteps", 0) >= cfg["timesteps"] else None


def train_task(arm: str, seed: int, cfg: dict) -> dict:
    """Train (resume, or skip when finished) one run; copy its summary and curve to
    RESULTS/rl_runs."""
    import torch

    from experiments.train_sb3 import CURVE, gait_set, train

    torch.set_num_threads(TORCH_THREADS)
    out = Path(cfg["runs"]) / run_name(arm, seed)
    ppo = {k: cfg[k] for k in ("n_steps", "batch_size", "gamma")}
    sac = {k: cfg[k] for k in SAC_KEYS if k in cfg}
    summary = finished_summary(out, cfg)
    if summary is None:
        log(f"train {out.name}: start")
        gaits = gait_set(cfg.get("gaits", "v1"))
        env = {k: v for k, v in (("gaits", gaits), ("action_mode", cfg.get("action_mode")))
               if v is not None}
        env.update(cfg.get("env", {}))  # the shifted condition
        summary = train(arm, cfg["timesteps"], seed, out, n_envs=cfg["n_envs"], resume=True,
                        progress=False, ppo_kwargs=ppo, procs=cfg["procs"],
                        env_kwargs=env or None, algo=cfg.get("algo", "ppo"), sac_kwargs=sac)
    dest = Path(cfg["results"]) / "rl_runs"
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(out / "train_summary.json", dest / f".{out.name}.json.partial")
    shutil.move(dest / f".{out.name}.json.partial", dest / f"{out.name}.json")
    shutil.copyfile(out / CURVE, dest / f".{out.name}.curve.csv.partial")
    shutil.move(dest / f".{out.name}.curve.csv.partial", dest / f"{out.name}.curve.csv")
    return {"run": out.name, "timesteps": summary["timesteps"], "wall_s": summary["wall_s"]}


def eval_task(arm: str, run_names: list[str], cfg: dict) -> list[dict]:
    """Evaluate one arm's runs together (``evaluate_policies.arm_evaluation``)."""
    import torch

    torch.set_num_threads(TORCH_THREADS)
    log(f"evaluate {arm}: start")
    return arm_evaluation([Path(cfg["runs"]) / n for n in run_names],
                          Path(cfg["results"]) / "rl_eval", cfg["eval"])


def baselines_task(cfg: dict) -> dict:
    return baselines_evaluation(Path(cfg["results"]) / "rl_eval", cfg["eval"])


def arms_of(jobs: list[tuple[str, int]]) -> dict[str, list[str]]:
    """Arm -> its run names, in the jobs' order."""
    out: dict[str, list[str]] = {}
    for arm, seed in jobs:
        out.setdefault(arm, []).append(run_name(arm, seed))
    return out


def run_local(jobs: list[tuple[str, int]], cfg: dict) -> tuple[list[dict], dict]:
    log("baselines: start")
    baselines = baselines_task(cfg)
    log("baselines: done")
    for arm, seed in jobs:
        s = train_task(arm, seed, cfg)
        log(f"train {s['run']}: done, {s['timesteps']} timesteps")
    evals = []
    for arm, names in arms_of(jobs).items():
        evals += eval_task(arm, names, cfg)
        log(f"evaluate {arm}: done")
    return evals, baselines


def run_ray(jobs: list[tuple[str, int]], cfg: dict, address: str | None) -> tuple[list, dict]:
    """The same tasks as ``run_local``, as Ray tasks: an arm's evaluation starts when its last
    run is trained. A training asks for ``procs`` - 0.5 CPUs (its worker processes; its
    learner waits while they step) and an evaluation for 0.5, so that one evaluation runs
    beside a training instead of holding a core idle."""
    import ray

    threads = {"OMP_NUM_THREADS": str(TORCH_THREADS), "MKL_NUM_THREADS": str(TORCH_THREADS)}
    if address:  # a cluster: ship the code (not the runs or the virtual env)
        runtime = {"working_dir": str(ROOT), "env_vars": threads,
                   "excludes": [".venv/", "runs/", "out/", ".git/", "results/*.gif"]}
        ray.init(address=address, runtime_env=runtime)
    else:
        # a new local instance, never one another study on this machine has started
        ray.init(address="local", include_dashboard=False,
                 runtime_env={"env_vars": {"PYTHONPATH": str(ROOT), **threads}})
    try:
        train_cpus = max(cfg["procs"] - EVAL_CPUS, EVAL_CPUS)
        have = ray.cluster_resources().get("CPU", 0.0)
        if train_cpus > have:
            raise ValueError(f"--procs {cfg['procs']}: a training needs {train_cpus} CPUs, the "
                             f"Ray cluster has {have}")
        train_r = ray.remote(num_cpus=train_cpus)(train_task)
        eval_r = ray.remote(num_cpus=EVAL_CPUS)(eval_task)
        base_r = ray.remote(num_cpus=EVAL_CPUS)(baselines_task)
        pending = {base_r.remote(cfg): ("baselines", None)}
        log("baselines: submitted")
        for arm, seed in jobs:
            pending[train_r.remote(arm, seed, cfg)] = ("train", run_name(arm, seed))
            log(f"train {run_name(arm, seed)}: submitted")
        waiting = {arm: set(names) for arm, names in arms_of(jobs).items()}
        evals, baselines, failed = {}, None, []
        while pending:
            [ref], _ = ray.wait(list(pending), num_returns=1)
            kind, name = pending.pop(ref)
            try:
                result = ray.get(ref)
            except ray.exceptions.RayError as e:  # the others go on; this one is rerun later
                log(f"{kind} {name or ''}: FAILED\n{e}")
                failed.append(f"{kind} {name or ''}".strip())
                continue
            if kind == "train":
                log(f"train {name}: done, {result['timesteps']} timesteps in "
                    f"{result['wall_s']:.0f} s")
                arm = name.rsplit("-s", 1)[0]
                waiting[arm].discard(name)
                if not waiting[arm]:
                    pending[eval_r.remote(arm, arms_of(jobs)[arm], cfg)] = ("evaluate", arm)
            elif kind == "evaluate":
                log(f"evaluate {name}: done")
                evals[name] = result
            else:
                log("baselines: done")
                baselines = result
        if failed:
            raise RuntimeError(f"{len(failed)} task(s) failed: {failed}; what finished is "
                               "stored, so the same command resumes the rest")
        return [r for arm in arms_of(jobs) for r in evals[arm]], baselines
    finally:
        ray.shutdown()


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--arms", nargs="+", default=list(ARMS), choices=ARMS,
                   help="arms to train (rhex_gym/bridge/arms.py)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4],
                   help="training seeds (one run per arm and seed)")
    p.add_argument("--timesteps", type=int, default=163840, help="env strides per run")
    for k, v in STUDY_PPO.items():
        p.add_argument(f"--{k.replace('_', '-')}", type=type(v), default=v,
                       help=f"PPO {k} of every run")
    p.add_argument("--procs", type=int, default=2,
                   help="worker processes per training (CPUs a training task takes)")
    p.add_argument("--held-out", type=int, default=HELD_OUT_TRACKS,
                   help="held-out random tracks of the evaluation")
    p.add_argument("--ood", type=int, default=OOD_TRACKS,
                   help="out-of-distribution tracks of the evaluation")
    p.add_argument("--eval-seed", type=int, default=0, help="seed of the evaluation episodes")
    p.add_argument("--eval-max-strides", type=int, default=None,
                   help="truncate evaluation episodes here (None: the env's 1000)")
    p.add_argument("--gaits", choices=["v1", "v2"], default="v1",
                   help="the action set of every arm and baseline: v1, BipedRHex-v1's nine "
                        "gaits (the stored study's); v2, all twelve (BipedRHex-v2)")
    p.add_argument("--runs", type=Path, default=None,
                   help="directory of the runs (RUNS/<arm>-s<seed>; default runs/, "
                        "runs/rl_v2 with --gaits v2, runs/continuous_ALGO with --action-mode "
                        "continuous, runs/continuous_ALGO_shift with --robot-variation or "
                        "--sensor)")
    p.add_argument("--results", type=Path, default=None,
                   help="directory of the results (default results/, results/rl_v2 with "
                        "--gaits v2, results/continuous_ALGO with --action-mode continuous, "
                        "results/continuous_ALGO_shift with --robot-variation or --sensor)")
    p.add_argument("--action-mode", choices=["discrete", "continuous"], default="discrete",
                   help="discrete: library gaits (--gaits); continuous: every arm sets its own "
                        "clock per stride, beside the continuous baselines")
    p.add_argument("--algo", choices=["ppo", "sac"], default="ppo",
                   help="ppo (either action mode) or sac (continuous only)")
    p.add_argument("--train-freq", type=int, default=1,
                   help="SAC: env steps per sub-env between updates [strides]")
    p.add_argument("--gradient-steps", type=int, default=1, help="SAC: gradient steps per update")
    p.add_argument("--robot-variation", choices=["default"], default=None,
                   help="continuous only: train and evaluate on robots that vary "
                        "(variation.DEFAULT_VARIATION), the shifted condition")
    p.add_argument("--sensor", choices=["default"], default=None,
                   help="continuous only: train and evaluate with the default hip-encoder "
                        "model (sensors.DEFAULT_SENSOR)")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--local", action="store_true",
                       help="run in this process, one task after the other, without Ray")
    group.add_argument("--address", default=None,
                       help="the Ray cluster's address (default: a local Ray instance)")
    a = p.parse_args(argv)
    v2 = a.gaits == "v2"
    sub = f"continuous_{a.algo}" if a.action_mode == "continuous" else "rl_v2" if v2 else None
    if sub and (a.robot_variation or a.sensor):
        sub += "_shift"
    a.runs = a.runs or (ROOT / "runs" / sub if sub else ROOT / "runs")
    a.results = a.results or (ROOT / "results" / sub if sub else ROOT / "results")
    for name in ("timesteps", "n_envs", "n_steps", "procs", "held_out"):
        if getattr(a, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(a, name)}")
    if a.batch_size < 2 or not 0 < a.gamma <= 1 or a.ood < 1 or min(a.seeds) < 0:
        p.error(f"--batch-size must be >= 2 ({a.batch_size}), --gamma in (0, 1] ({a.gamma}), "
                f"--ood >= 1 ({a.ood}), --seeds >= 0 ({a.seeds})")
    if a.n_envs % a.procs:
        p.error(f"--n-envs ({a.n_envs}) must be a multiple of --procs ({a.procs})")
    if a.algo == "sac" and a.action_mode != "continuous":
        p.error("--algo sac needs a Box action space: add --action-mode continuous")
    if a.action_mode == "continuous" and a.gaits != "v1":
        p.error("--gaits chooses the discrete action set; drop it with --action-mode continuous")
    shift = {k: v for k, v in (("robot_variation", a.robot_variation), ("sensor", a.sensor))
             if v is not None}
    if shift and a.action_mode != "continuous":
        p.error("--robot-variation and --sensor are of the continuous study; the discrete "
                "one's shift is experiments/studies/shift_eval.py")
    if a.train_freq < 1 or a.gradient_steps < 1:
        p.error("--train-freq and --gradient-steps must be >= 1")
    if not a.local:
        try:
            import ray  # noqa: F401
        except ImportError:
            p.error('Ray is not installed: pip install -e ".[cluster]", or run with --local')
    from experiments.train_sb3 import check_run, gait_set, run_gaits
    from rhex_gym.bridge.arms import STUDY_GAITS

    jobs = list(dict.fromkeys((arm, s) for s in a.seeds for arm in a.arms))  # seed-major
    cfg = {"runs": str(a.runs), "results": str(a.results), "timesteps": a.timesteps,
           "procs": a.procs, **{k: getattr(a, k) for k in STUDY_PPO},
           "eval": eval_config(a.held_out, a.ood, a.eval_seed, a.eval_max_strides,
                               gait_set(a.gaits), a.action_mode, shift)}
    if shift:
        cfg["env"] = shift
    if a.gaits != "v1":  # absent for v1, as in the studies stored before the choice
        cfg["gaits"] = a.gaits
    if a.action_mode != "discrete":  # absent for the discrete studies stored before
        cfg["action_mode"] = a.action_mode
    if a.algo != "ppo":
        cfg.update({"algo": a.algo, "train_freq": a.train_freq,
                    "gradient_steps": a.gradient_steps})

    want = gait_set(a.gaits) or list(STUDY_GAITS)
    for arm, seed in jobs:  # a run of another gait set or preview: refuse before starting
        config = a.runs / run_name(arm, seed) / "config.json"
        if config.exists():
            run = json.loads(config.read_text())
            try:
                check_run(config.parent, run)
            except ValueError as e:
                p.error(str(e))
            if run_gaits(run) != want:
                p.error(f"{config.parent}: trained with the gaits {run_gaits(run)}, but "
                        f"--gaits {a.gaits} asks for {want}; use another --runs directory")
    evals, baselines = run_local(jobs, cfg) if a.local else run_ray(jobs, cfg, a.address)
    result = finish(evals, baselines, cfg["eval"])
    curves = {run_name(arm, s): a.results / "rl_runs" / f"{run_name(arm, s)}.curve.csv"
              for arm, s in jobs}
    result["budget"] = budget_check(curves, a.timesteps)
    result["study"] = {k: v for k, v in cfg.items() if k not in ("runs", "results")}
    write_json_atomic(a.results / "rl_eval.json", result)
    write_text_atomic(a.results / "rl_eval.md", markdown_table(result))
    plot(result, a.results / "rl_eval.png")
    plot_curves(curves, a.results / "rl_curves.png")
    log(f"wrote {a.results / 'rl_eval.json'}, rl_eval.md, rl_eval.png, rl_curves.png")
    return result


if __name__ == "__main__":
    main()
