"""Train a gait policy (SB3, MlpPolicy: PPO, or SAC on the continuous clock) on random tracks.

    python experiments/train_sb3.py --arm proprio|history|label|label-dynamic|oracle
        [--timesteps 163840] [--seed 0] [--out DIR] [--n-envs 64] [--n-steps 256]
        [--procs 1] [--checkpoint-every N] [--resume] [--sb3-make-vec-env]
        [--action-mode discrete|continuous] [--algo ppo|sac]

``--action-mode discrete`` (default): one library gait per stride (``--gaits``);
``continuous``: the policy sets its own clock (t_c, duty, phi_s, phi_0) every stride, a
``Box(-1, 1, (4,))``. ``--algo ppo`` fits either (a categorical or a Gaussian policy);
``--algo sac`` fits only the continuous one, and is refused for discrete actions. SAC's
checkpoints carry its replay buffer, so that a resumed run learns from what it had seen.

A new random track every episode (``track="random"``). The envs are the native vector env
(``gym.make_vec(..., vectorization_mode="vector_entry_point")``, the arm's wrappers from
``arms.make_vec_arm``, seen by SB3 through ``wrappers.gym.sb3_vec_env.SB3VecEnv``); with
``--sb3-make-vec-env`` SB3's ``make_vec_env`` of single envs instead (``arms.make_env``), the
slower path of earlier runs.
Writes into DIR: ``config.json`` (the resolved configuration), ``tb/`` (TensorBoard),
``checkpoints/ckpt_<steps>_steps.zip`` (after each update that crosses a multiple of
``--checkpoint-every``; written atomically), and ``model.zip`` at the end. Observations are
normalised by SB3's ``VecNormalize`` (running mean and variance, rewards left as they are):
the fields differ in scale by four orders of magnitude (hip angles in rad, motor energy in J,
the oracle's hardening in N/m). Its statistics are saved beside every model as
``<name>.vecnormalize.pkl``; ``load_policy`` applies them at evaluation. ``--resume``
continues from the newest loadable checkpoint, so that an interrupted run ends with the same
number of timesteps as an uninterrupted one.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rhex_gym.bridge.arms import ARMS, STUDY_GAITS, arm_preview, make_env, make_vec_arm  # noqa: E402
from rhex_gym.results_io import check_writable, machine, write_json_atomic  # noqa: E402
from rhex_gym.world.gaits import GAIT_LIBRARY  # noqa: E402

PPO_DEFAULTS = {"n_steps": 256, "batch_size": 64, "n_epochs": 10, "gamma": 0.99,
                "learning_rate": 3e-4, "ent_coef": 0.01}
# SB3's SAC defaults but the buffer (10^6 strides is more than a run here takes) and the
# discount, which is the PPO runs' (a stride's effect lasts a few strides)
SAC_DEFAULTS = {"learning_rate": 3e-4, "buffer_size": 300_000, "learning_starts": 100,
                "batch_size": 256, "gamma": 0.99, "train_freq": 1, "gradient_steps": 1}
ALGOS = ("ppo", "sac")


def algo_class(algo: str, action_mode: str):
    """The SB3 class of ``algo`` for the action mode, refusing one that does not fit."""
    from stable_baselines3 import PPO, SAC

    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {list(ALGOS)}, got {algo!r}")
    if action_mode not in ("discrete", "continuous"):
        raise ValueError(f"action_mode must be 'discrete' or 'continuous', got {action_mode!r}")
    if algo == "sac" and action_mode != "continuous":
        raise ValueError("algo 'sac' needs a Box action space: use --action-mode continuous "
                         "(the discrete gait choice is PPO's)")
    return {"ppo": PPO, "sac": SAC}[algo]


def replay_path(model_path: Path) -> Path:
    """SAC's replay buffer saved beside a model or checkpoint."""
    return model_path.with_name(f"{model_path.stem}.replay.pkl")


def checkpoints(out: Path) -> list[Path]:
    """Checkpoints and the final model of a run, newest first."""
    found = list((out / "checkpoints").glob("ckpt_*_steps.zip"))
    if (out / "model.zip").exists():
        found.append(out / "model.zip")
    return sorted(found, key=lambda p: p.stat().st_mtime, reverse=True)


def latest_checkpoint(out: Path) -> Path | None:
    found = checkpoints(out)
    return found[0] if found else None


def stats_path(model_path: Path) -> Path:
    """The VecNormalize statistics saved beside a model or checkpoint."""
    return model_path.with_name(f"{model_path.stem}.vecnormalize.pkl")


def save_atomic(model, path: Path) -> None:
    """Save the observation statistics, then the model, each to a temporary file next to its
    path and then renamed: a kill never leaves half a checkpoint, and a model file always has
    its statistics."""
    path.parent.mkdir(parents=True, exist_ok=True)
    venv = model.get_env()
    if hasattr(venv, "obs_rms"):
        stats = stats_path(path)
        tmp_stats = stats.with_name(f".{stats.name}.partial")
        venv.save(tmp_stats)
        os.replace(tmp_stats, stats)
    if hasattr(model, "replay_buffer") and model.replay_buffer is not None:
        buf = replay_path(path)
        tmp_buf = buf.with_name(f".{buf.stem}.partial.pkl")
        model.save_replay_buffer(tmp_buf)
        os.replace(tmp_buf, buf)
    tmp = path.with_name(f".{path.stem}.partial.zip")
    model.save(tmp)
    os.replace(tmp, path)


CURVE = "curve.csv"  # a run's learning curve: one row per rollout


def read_curve(out: Path, name: str = CURVE) -> list[dict]:
    """A run's learning curve (``out/name``): per rollout ``timesteps``, ``episodes`` ended in
    it and their ``mean_return`` and ``mean_strides`` (nan: none ended)."""
    import csv

    path = out / name
    if not path.exists():
        return []
    with path.open() as f:
        return [{k: (int(v) if k in ("timesteps", "episodes") else float(v))
                 for k, v in row.items()} for row in csv.DictReader(f)]


def _learning_curve_callback():
    from stable_baselines3.common.callbacks import BaseCallback

    class LearningCurve(BaseCallback):
        """Appends a row to ``curve.csv`` after each rollout: the training episodes (stochastic
        policy, VecMonitor's ``info["episode"]``) that ended in it. On resume, rows past the
        checkpoint are dropped first, so a resumed run's curve has each rollout once."""

        def __init__(self, path: Path, start: int):
            super().__init__()
            self.path, self.returns, self.lengths = path, [], []
            kept = [r for r in read_curve(path.parent) if r["timesteps"] <= start]
            self._write(kept, "w")

        def _write(self, rows: list[dict], mode: str) -> None:
            import csv

            with self.path.open(mode, newline="") as f:
                w = csv.DictWriter(f, ["timesteps", "episodes", "mean_return", "mean_strides"])
                if mode == "w":
                    w.writeheader()
                w.writerows(rows)

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                if "episode" in info:
                    self.returns.append(info["episode"]["r"])
                    self.lengths.append(info["episode"]["l"])
            return True

        def _on_rollout_end(self) -> None:
            n = len(self.returns)

            def mean(v):
                return float(sum(v) / n) if n else float("nan")

            self._write([{"timesteps": self.model.num_timesteps, "episodes": n,
                          "mean_return": mean(self.returns),
                          "mean_strides": mean(self.lengths)}], "a")
            self.returns, self.lengths = [], []

    return LearningCurve


def gait_params(gaits=STUDY_GAITS) -> dict[str, list[float]]:
    """The gaits as recorded in a run's config: name -> [t_c, duty, phi_s, phi_0]."""
    return {n: [GAIT_LIBRARY[n].period, GAIT_LIBRARY[n].duty, GAIT_LIBRARY[n].sweep,
                GAIT_LIBRARY[n].offset] for n in gaits}


def gait_set(name: str) -> list[str] | None:
    """``--gaits``: None for "v1" (the study's gaits, left out of a run's env so that its
    config is that of the runs before the choice), the whole library for "v2"."""
    if name not in ("v1", "v2"):
        raise ValueError(f"gaits must be 'v1' or 'v2', got {name!r}")
    return None if name == "v1" else list(GAIT_LIBRARY)


def run_gaits(config: dict) -> list[str]:
    """The gaits a run's actions index: its env's ``gaits`` (``--gaits``), else the study's
    (``arms.STUDY_GAITS``, every run before the gait set could be chosen)."""
    return list(config.get("env", {}).get("gaits", STUDY_GAITS))


def check_gaits(run_dir: Path, config: dict) -> None:
    """A policy's actions index the gaits it was trained with: refuse another set, by names
    and, where the run recorded them (``gait_params``), by clock parameters too."""
    want = run_gaits(config)
    unknown = [n for n in want if n not in GAIT_LIBRARY]
    if config.get("gaits") != want or unknown:
        raise ValueError(f"{run_dir}: trained with gaits {config.get('gaits')} (None: before "
                         f"they were recorded), but its env's are {want}"
                         + (f", and {unknown} are not library gaits" if unknown else "")
                         + "; retrain it in a new directory")
    recorded = config.get("gait_params")
    if recorded is not None:
        now = gait_params(want)
        changed = [n for n in now if recorded.get(n) != now[n]]
        if changed:
            raise ValueError(f"{run_dir}: gait {changed[0]!r} was {recorded.get(changed[0])} "
                             f"(t_c, duty, phi_s, phi_0) in training, but is now "
                             f"{now[changed[0]]}; retrain it in a new directory")


def check_run(run_dir: Path, config: dict) -> None:
    """A run can be resumed, reused or loaded only with the gait library (``check_gaits``)
    and the arm's look-ahead it was trained with."""
    check_gaits(run_dir, config)
    trained = config.get("privileged_preview", 0.0)  # runs before it was recorded had none
    if trained != arm_preview(config["arm"]):
        raise ValueError(f"{run_dir}: trained with privileged_preview = {trained} m, but the "
                         f"{config['arm']!r} arm now has {arm_preview(config['arm'])} m")


def load_batch_policy(run_dir: Path, model_path: Path | None = None):
    """``act(obs batch) -> gait indices`` of a finished run (deterministic), with its
    observation normalisation applied; ``model_path``: one of its checkpoints instead of its
    ``model.zip`` (with the statistics saved beside it)."""
    import pickle

    import numpy as np

    config = json.loads((run_dir / "config.json").read_text())
    check_run(run_dir, config)
    mode = config.get("env", {}).get("action_mode", "discrete")
    model_path = run_dir / "model.zip" if model_path is None else Path(model_path)
    model = algo_class(config.get("algo", "ppo"), mode).load(model_path, device="cpu")
    now = make_env(config["arm"], track="uniform:15000", gaits=run_gaits(config),
                   **({"action_mode": mode} if mode != "discrete" else {})
                   ).observation_space.shape
    if model.observation_space.shape != now:
        raise ValueError(f"{run_dir}: trained on observations of shape "
                         f"{model.observation_space.shape}, but the {config['arm']!r} arm now "
                         f"gives {now} (the label wrappers gained label_age and since_steady "
                         "in 0.3.0); retrain it in a new directory")
    stats = stats_path(model_path)
    norm = None
    if config.get("normalize_observations"):
        if not stats.exists():
            raise FileNotFoundError(f"{run_dir}: trained on normalised observations but "
                                    f"{stats.name} is missing")
        with stats.open("rb") as f:
            norm = pickle.load(f)  # a VecNormalize without its env; only its statistics used
        norm.training = False

    kind = np.int64 if mode == "discrete" else np.float32

    def act(obs):
        o = np.asarray(obs, np.float32)
        o = norm.normalize_obs(o) if norm is not None else o
        return np.asarray(model.predict(o, deterministic=True)[0], kind)

    return act


def load_policy(run_dir: Path):
    """``act(obs) -> action`` of a finished run, for one env (``load_batch_policy``): a gait
    index, or a clock in action units for a continuous run."""
    batch = load_batch_policy(run_dir)

    def act(obs):
        a = batch(obs[None])[0]
        return int(a) if a.ndim == 0 else a

    return act


def make_train_env(arm: str, n_envs: int, seed: int, vec_env: str, procs: int = 1,
                   env_kwargs: dict | None = None):
    """The SB3 VecEnv of an arm: ``vec_env`` "native" (the native vector env; with ``procs``
    > 1, that many worker processes of n_envs / procs sub-envs each, stepped at once) or "sb3"
    (SB3's ``make_vec_env`` of single envs, DummyVecEnv). The sub-envs, their seeds and so the
    trajectories are the same for any ``procs``. ``env_kwargs``: more env arguments
    (``robot_variation``, ``sensor``). The native path's ``infos`` hold only what SB3 reads
    (``TimeLimit.truncated``, ``terminal_observation``, VecMonitor's ``episode``): unbatching
    the env's info arrays into a dict per sub-env every step cost about a tenth of a step at
    one sub-env (``benchmark_vector_env.py --sb3``)."""
    kw = env_kwargs or {}
    if vec_env == "native":
        from wrappers.gym.sb3_vec_env import SB3VecEnv

        if procs > 1:
            from functools import partial

            from rhex_gym.process_vector_env import ProcessVectorEnv

            if n_envs % procs:
                raise ValueError(f"n_envs = {n_envs} must be a multiple of procs = {procs}")
            inner = ProcessVectorEnv([partial(make_vec_arm, arm, n_envs // procs, **kw)]
                                     * procs)
        else:
            inner = make_vec_arm(arm, n_envs, **kw)
        from stable_baselines3.common.vec_env import VecMonitor

        venv = VecMonitor(SB3VecEnv(inner, info_keys=()))  # episode returns, lengths
        venv.seed(seed)  # sub-env i: seed + i, as make_vec_env seeds env i
        return venv
    if vec_env == "sb3":
        from stable_baselines3.common.env_util import make_vec_env

        return make_vec_env(lambda: make_env(arm, **kw), n_envs=n_envs, seed=seed)
    raise ValueError(f"vec_env must be 'native' or 'sb3', got {vec_env!r}")


def train(arm: str, timesteps: int, seed: int, out: Path, n_envs: int = 64,
          checkpoint_every: int | None = None, resume: bool = False, progress: bool = True,
          ppo_kwargs: dict | None = None, stop_after: int | None = None,
          vec_env: str = "native", procs: int = 1, env_kwargs: dict | None = None,
          algo: str = "ppo", sac_kwargs: dict | None = None) -> dict:
    """Train (or resume) one run; returns the run summary. ``checkpoint_every`` [timesteps]:
    None for every 4 rollouts. ``stop_after``: stop early once that many timesteps are done,
    as if killed (for the resume test). ``env_kwargs``: ``robot_variation``, ``sensor``,
    ``gaits``, ``action_mode`` (recorded in the config as ``env``). ``algo``: "ppo"
    (``ppo_kwargs`` over ``PPO_DEFAULTS``) or "sac" (``sac_kwargs`` over ``SAC_DEFAULTS``;
    continuous actions only)."""
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize

    out.mkdir(parents=True, exist_ok=True)
    import torch

    if "OMP_NUM_THREADS" in os.environ:  # one thread per run when runs share the cores
        torch.set_num_threads(int(os.environ["OMP_NUM_THREADS"]))
    mode = (env_kwargs or {}).get("action_mode", "discrete")
    Algo = algo_class(algo, mode)
    if algo == "ppo":
        hyper = {**PPO_DEFAULTS, **(ppo_kwargs or {})}
        rollout = hyper["n_steps"] * n_envs
    else:
        hyper = {**SAC_DEFAULTS, **(sac_kwargs or {})}
        rollout = hyper["train_freq"] * n_envs
    if checkpoint_every is None:
        checkpoint_every = 4 * rollout if algo == "ppo" else 2000 * rollout
    config = {"arm": arm, "timesteps": timesteps, "seed": seed, "n_envs": n_envs,
              "vec_env": vec_env, "procs": procs, "track": "random",
              "checkpoint_every": checkpoint_every,
              "normalize_observations": True,
              "gaits": list((env_kwargs or {}).get("gaits", STUDY_GAITS)),
              "privileged_preview": arm_preview(arm),
              **({"ppo": hyper} if algo == "ppo" else {"algo": algo, algo: hyper}),
              "machine": machine()}
    config["gait_params"] = gait_params(config["gaits"])
    if mode == "continuous" and arm.startswith("label"):  # what labels its strides
        import hashlib

        from wrappers.core.clock_model import SHIPPED_CLOCK_MODEL

        config["clock_model_sha256"] = hashlib.sha256(
            SHIPPED_CLOCK_MODEL.read_bytes()).hexdigest()[:16]
    if env_kwargs:
        config["env"] = dict(env_kwargs)
    if checkpoint_every % rollout:
        raise ValueError(f"checkpoint_every = {checkpoint_every} must be a multiple of the "
                         f"rollout ({'n_steps' if algo == 'ppo' else 'train_freq'} x n_envs "
                         f"= {rollout}), so that a resumed run ends where an uninterrupted "
                         "one does")
    cfg_path = out / "config.json"
    before = None  # the run's observation shape, where it was recorded
    if resume and cfg_path.exists():
        old = json.loads(cfg_path.read_text())
        before = old.get("obs_shape")
        for key in ("arm", "seed", "n_envs", "vec_env", "ppo", "algo", "sac",
                    "checkpoint_every", "normalize_observations", "env"):
            if old.get(key, "sb3" if key == "vec_env" else None) != config.get(key):
                raise ValueError(f"--resume: {key} = {config.get(key)!r} differs from the run's "
                                 f"{old.get(key)!r} in {cfg_path}")
        check_run(out, old)
        if "gait_params" not in old:  # recorded before clocks were: do not vouch for them now
            del config["gait_params"]
    raw = make_train_env(arm, n_envs, seed, vec_env, procs, env_kwargs)
    config["obs_shape"] = list(raw.observation_space.shape)
    if before is not None and before != config["obs_shape"]:
        raw.close()
        raise ValueError(f"--resume: the {arm!r} arm's observation has shape "
                         f"{config['obs_shape']}, the run's {before}; start a new run")
    write_json_atomic(cfg_path, config)
    model = None
    for ckpt in (checkpoints(out) if resume else []):
        try:
            venv = VecNormalize.load(str(stats_path(ckpt)), raw)
            model = Algo.load(ckpt, env=venv, tensorboard_log=str(out / "tb"))
            if algo == "sac":
                model.load_replay_buffer(replay_path(ckpt))
            print(f"resuming from {ckpt.name} at {model.num_timesteps} timesteps")
            break
        except Exception as e:  # noqa: BLE001 - a damaged file: fall back to an older one
            print(f"cannot load {ckpt.name} ({type(e).__name__}); trying an older checkpoint")
    fresh = model is None
    if fresh:
        venv = VecNormalize(raw, norm_obs=True, norm_reward=False, clip_obs=10.0,
                            gamma=hyper["gamma"])
        model = Algo("MlpPolicy", venv, seed=seed, verbose=0, tensorboard_log=str(out / "tb"),
                     **hyper)
    remaining = timesteps - model.num_timesteps

    LearningCurve = _learning_curve_callback()

    class Checkpoint(BaseCallback):
        """Saves at the start of a rollout, i.e. after the previous update: a resumed run
        repeats no environment step and loses no update."""

        def _on_rollout_start(self) -> None:
            n = self.model.num_timesteps
            if n > 0 and n % checkpoint_every == 0:
                save_atomic(self.model, out / "checkpoints" / f"ckpt_{n}_steps.zip")

        def _on_step(self) -> bool:
            return stop_after is None or self.model.num_timesteps < stop_after

    callbacks = [Checkpoint(), LearningCurve(out / CURVE, model.num_timesteps)]
    t0 = time.perf_counter()
    if remaining > 0:
        model.learn(total_timesteps=remaining, reset_num_timesteps=fresh,
                    callback=callbacks, progress_bar=progress, tb_log_name=algo)
    wall = time.perf_counter() - t0
    done = int(model.num_timesteps)
    if remaining <= 0:  # already finished: keep the run's own summary and timing
        venv.close()
        summary_path = out / "train_summary.json"
        return json.loads(summary_path.read_text()) if summary_path.exists() else \
            {"timesteps": done, "wall_s": 0.0, "strides_per_s": 0.0}
    if stop_after is None or done >= timesteps:
        save_atomic(model, out / "model.zip")
    summary = {"timesteps": done, "wall_s": wall,
               "strides_per_s": (done - (timesteps - remaining)) / wall if wall > 0 else 0.0}
    write_json_atomic(out / "train_summary.json", {**config, **summary})
    venv.close()
    return summary


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--arm", choices=ARMS, required=True, default=argparse.SUPPRESS,
                   help="the observation arm (from rhex_gym/bridge/arms.py)")
    p.add_argument("--timesteps", type=int, default=163840,
                   help="env steps (strides), rounded up by SB3 to whole steps of all "
                        "--n-envs sub-envs; the default is the RL study's budget")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the learner (PPO or SAC) and of the sub-envs (sub-env i: "
                        "seed + i), >= 0")
    p.add_argument("--out", type=Path, default=None,
                   help="run directory (config.json, checkpoints, model.zip; None: "
                        "runs/<arm>-<algo>-<action mode>-s<seed>, which git ignores)")
    p.add_argument("--n-envs", type=int, default=None,
                   help="sub-envs stepped together (None: 64 for PPO, 8 for SAC, whose "
                        "learner takes a gradient step per --train-freq strides of each)")
    p.add_argument("--n-steps", type=int, default=PPO_DEFAULTS["n_steps"],
                   help="PPO rollout length per sub-env [strides]")
    p.add_argument("--batch-size", type=int, default=None,
                   help=f"minibatch size (None: {PPO_DEFAULTS['batch_size']} for PPO, "
                        f"{SAC_DEFAULTS['batch_size']} for SAC)")
    p.add_argument("--gamma", type=float, default=None,
                   help=f"discount per stride (None: {PPO_DEFAULTS['gamma']} for PPO, "
                        f"{SAC_DEFAULTS['gamma']} for SAC)")
    p.add_argument("--checkpoint-every", type=int, default=None,
                   help="timesteps between checkpoints (None: every 4 rollouts)")
    p.add_argument("--procs", type=int, default=1,
                   help="worker processes of the native vector env (2 uses both cores of a "
                        "2-core machine); results do not depend on it")
    p.add_argument("--sb3-make-vec-env", action="store_true",
                   help="SB3's make_vec_env of single envs instead of the native vector env")
    p.add_argument("--robot-variation", choices=["default"], default=None,
                   help="train on robots that vary (variation.DEFAULT_VARIATION)")
    p.add_argument("--sensor", choices=["default"], default=None,
                   help="train on the default hip-encoder model (sensors.DEFAULT_SENSOR)")
    p.add_argument("--gaits", choices=["v1", "v2"], default="v1",
                   help="the action set: v1, BipedRHex-v1's nine gaits (the stored studies'); "
                        "v2, all twelve of the library (BipedRHex-v2)")
    p.add_argument("--action-mode", choices=["discrete", "continuous"], default="discrete",
                   help="discrete: a library gait per stride (--gaits); continuous: the "
                        "policy's own clock (t_c, duty, phi_s, phi_0) per stride, Box(-1, 1)")
    p.add_argument("--algo", choices=ALGOS, default="ppo",
                   help="ppo (either action mode) or sac (continuous only)")
    p.add_argument("--train-freq", type=int, default=SAC_DEFAULTS["train_freq"],
                   help="SAC: env steps per sub-env between updates [strides]")
    p.add_argument("--gradient-steps", type=int, default=SAC_DEFAULTS["gradient_steps"],
                   help="SAC: gradient steps per update")
    p.add_argument("--learning-starts", type=int, default=SAC_DEFAULTS["learning_starts"],
                   help="SAC: strides collected before the first update")
    p.add_argument("--buffer-size", type=int, default=SAC_DEFAULTS["buffer_size"],
                   help="SAC: replay buffer [strides] (held in memory and in each checkpoint)")
    p.add_argument("--resume", action="store_true", help="continue from the newest checkpoint")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    a = p.parse_args(argv)
    if a.n_envs is None:
        a.n_envs = 8 if a.algo == "sac" else 64
    if a.out is None:
        a.out = Path(__file__).resolve().parents[1] / "runs" / \
            f"{a.arm}-{a.algo}-{a.action_mode}-s{a.seed}"
    if a.gamma is not None and not 0.0 < a.gamma <= 1.0:
        p.error(f"--gamma must be in (0, 1], got {a.gamma}")
    for flag, value, least in (("--timesteps", a.timesteps, 1), ("--n-envs", a.n_envs, 1),
                               ("--n-steps", a.n_steps, 1), ("--procs", a.procs, 1),
                               ("--batch-size", a.batch_size, 2),
                               ("--checkpoint-every", a.checkpoint_every, 1),
                               ("--train-freq", a.train_freq, 1),
                               ("--gradient-steps", a.gradient_steps, 1),
                               ("--buffer-size", a.buffer_size, 1),
                               ("--learning-starts", a.learning_starts, 0),
                               ("--seed", a.seed, 0)):
        if value is not None and value < least:
            p.error(f"{flag} must be >= {least}, got {value}")
    if not a.resume and (a.out / "config.json").exists():
        p.error(f"--out {a.out} already holds a run (config.json): pass --resume to continue "
                "it, or choose another --out")
    if a.algo == "sac" and a.timesteps <= a.learning_starts:
        print(f"warning: --timesteps {a.timesteps} <= --learning-starts {a.learning_starts}: "
              "SAC collects strides but makes no update", file=sys.stderr)
    try:
        check_writable(a.out / "config.json", "--out")
    except OSError as e:
        p.error(str(e))
    try:
        algo_class(a.algo, a.action_mode)
    except ValueError as e:
        p.error(f"--algo {a.algo}: {e}")
    given = {k: v for k, v in (("batch_size", a.batch_size), ("gamma", a.gamma))
             if v is not None}  # else the algorithm's default (PPO_DEFAULTS, SAC_DEFAULTS)
    s = train(a.arm, a.timesteps, a.seed, a.out, a.n_envs, a.checkpoint_every, a.resume,
              not a.no_progress, ppo_kwargs={"n_steps": a.n_steps, **given},
              vec_env="sb3" if a.sb3_make_vec_env else "native", procs=a.procs,
              env_kwargs={k: v for k, v in (("robot_variation", a.robot_variation),
                                            ("sensor", a.sensor), ("gaits", gait_set(a.gaits)),
                                            ("action_mode", None if a.action_mode == "discrete"
                                             else a.action_mode))
                          if v is not None},
              algo=a.algo, sac_kwargs={**given, "train_freq": a.train_freq,
                                       "gradient_steps": a.gradient_steps,
                                       "learning_starts": a.learning_starts,
                                       "buffer_size": a.buffer_size})
    print(f"{a.arm} seed {a.seed}: {s['timesteps']} timesteps in {s['wall_s']:.0f} s "
          f"({s['strides_per_s']:.0f} env strides/s) -> {a.out}")
    return s


if __name__ == "__main__":
    main()
