"""Measurements of the native vector env for ``benchmark_env.py`` (robot-s per wall-s), and
the vector env at small N against single envs in the same run:

    python experiments/benchmark_vector_env.py [--sizes 1 2 4 8] [--blocks 15]
        [--action-mode discrete|continuous] [--traces | --label | --sb3 ARM] [--json FILE]

``--sb3 ARM``: the same comparison one level up, as SB3 steps them: ``train_sb3.py``'s VecEnv of
the arm on the native vector env against SB3's ``make_vec_env`` of single envs.
"""

from __future__ import annotations

import multiprocessing
import statistics
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import rhex_gym  # noqa: F401

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # experiments.train_sb3 (--sb3)

ENV_ID = "rhex_gym:BipedRHex-v2"
DEFAULT_ACTION = 1  # "default" gait of the library: every sub-env strides 0.6 s, none idles


def track_kwargs(track: str, n: int) -> dict:
    """Env arguments for a benchmark track. "mixed": sub-env i walks the mixed track rotated
    by i segments, so that every ground of it is under an eighth of the robots from the first
    stride (a few strides of the plain mixed track never leave its first, firm segment)."""
    if track != "mixed":
        return {"track": track}
    from rhex_gym.world.track import resolve_track

    segs = list(resolve_track("mixed").segments)
    return {"tracks": [segs[i % len(segs):] + segs[:i % len(segs)] for i in range(n)]}


def _steps_for(n: int) -> int:
    """Vector steps per measurement: about the same wall time at every N."""
    return int(min(20, max(4, 64 // n)))


def vector_rate(n: int, track: str, seed: int, steps: int | None = None,
                start_at: float | None = None, engine: str | None = None) -> float:
    """Simulated robot-seconds per wall-second of the vector env (one process; ``engine``:
    the env's argument, None its default)."""
    env = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point",
                       engine=engine, **track_kwargs(track, n))
    env.reset(seed=seed)
    act = np.full(n, DEFAULT_ACTION)
    env.step(act)  # warm-up: clock tables, caches
    if start_at is not None:
        time.sleep(max(0.0, start_at - time.time()))
    steps = steps or _steps_for(n)
    robot_s = 0.0
    t0 = time.perf_counter()
    for _ in range(steps):
        *_, info = env.step(act)
        robot_s += float(info["sim_time"][info["_sim_time"]].sum())
    wall = time.perf_counter() - t0
    env.close()
    return robot_s / wall


def _single_tracks(track: str, n: int) -> list:
    kw = track_kwargs(track, n)
    return kw["tracks"] if "tracks" in kw else [track] * n


def single_rate(track: str, seed: int, steps: int = 24) -> float:
    """The single env, on the same tracks as the vector env's first 8 sub-envs in turn."""
    sim = wall = 0.0
    tracks = _single_tracks(track, 8)
    for k, tr in enumerate(tracks):
        env = gym.make(ENV_ID, track=tr)
        env.reset(seed=seed + k)
        env.step(DEFAULT_ACTION)
        t0 = time.perf_counter()
        for _ in range(steps // len(tracks)):
            *_, term, trunc, info = env.step(DEFAULT_ACTION)
            sim += info["gait"]["period"]
            if term or trunc:
                env.reset()
        wall += time.perf_counter() - t0
    return sim / wall


def gym_vector_rate(mode: str, n: int, track: str, seed: int, steps: int = 10) -> float:
    """Gymnasium's SyncVectorEnv or AsyncVectorEnv of the single env, sub-env i on the same
    track as the native vector env's sub-env i."""
    fns = [lambda tr=tr: gym.make(ENV_ID, track=tr) for tr in _single_tracks(track, n)]
    env = (gym.vector.SyncVectorEnv if mode == "sync" else gym.vector.AsyncVectorEnv)(fns)
    env.reset(seed=seed)
    act = np.full(n, DEFAULT_ACTION)
    env.step(act)
    t0 = time.perf_counter()
    sim = 0.0
    for _ in range(steps):
        *_, info = env.step(act)
        sim += float(np.sum(info["gait"]["period"]))
    wall = time.perf_counter() - t0
    env.close()
    return sim / wall


def _rate_job(args) -> float:
    return vector_rate(*args)


def two_process_rate(n: int, track: str, seed: int, steps: int) -> tuple[float, list[float]]:
    """Two processes each stepping its own vector env over the same wall interval."""
    ctx = multiprocessing.get_context("spawn")
    start_at = time.time() + 8.0  # after both have imported and warmed up
    with ctx.Pool(2) as pool:
        rates = pool.map(_rate_job, [(n, track, seed + k, steps, start_at) for k in range(2)])
    return float(sum(rates)), rates


def label_share(n: int, track: str, seed: int, steps: int = 4) -> float:
    """Fraction of the labelled vector step spent in the label wrapper (classifiers)."""
    from wrappers.gym.vector_observation import VectorTerrainLabelObservation

    env = VectorTerrainLabelObservation(gym.make_vec(
        ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **track_kwargs(track, n)))
    env.reset(seed=seed)
    act = np.full(n, DEFAULT_ACTION)
    inner_step = env.env.step
    inner = [0.0]

    def timed(a):
        t = time.perf_counter()
        out = inner_step(a)
        inner[0] += time.perf_counter() - t
        return out

    env.env.step = timed
    for _ in range(3):  # past the first strides, when no stride is steady yet
        env.step(act)
    inner[0] = 0.0
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(act)
    total = time.perf_counter() - t0
    return (total - inner[0]) / total


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def memory_over(n: int, robot_substeps: float, track: str, seed: int) -> dict:
    """Resident memory [MB] over ``robot_substeps`` robot-substeps of the vector env."""
    env = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point",
                       **track_kwargs(track, n))
    env.reset(seed=seed)
    act = np.full(n, DEFAULT_ACTION)
    env.step(act)
    per_step = n * 1200  # the default gait: 0.6 s of 0.5 ms substeps
    steps = int(np.ceil(robot_substeps / per_step))
    marks = [rss_mb()]
    for k in range(steps):
        env.step(act)
        if k in (steps // 2, steps - 1):
            marks.append(rss_mb())
    env.close()
    return {"num_envs": n, "robot_substeps": steps * per_step, "rss_mb_start": marks[0],
            "rss_mb_half": marks[1], "rss_mb_end": marks[-1]}


def ppo_rate(arm: str, n_envs: int, n_steps: int, procs: int, rollouts: int, seed: int) -> float:
    """Env strides per second of ``train_sb3.train`` over ``rollouts`` PPO rollouts (its own
    figure: timesteps over the wall time of ``learn``, updates included)."""
    import tempfile
    from pathlib import Path

    from experiments.train_sb3 import train

    with tempfile.TemporaryDirectory() as d:
        s = train(arm, n_envs * n_steps * rollouts, seed, Path(d) / "run", n_envs=n_envs,
                  progress=False, ppo_kwargs={"n_steps": n_steps, "batch_size": 256},
                  procs=procs)
    return float(s["strides_per_s"])


def ppo_rate_sb3(seed: int, n_envs: int = 4, rollouts: int = 2) -> float:
    """The earlier path for comparison: SB3's make_vec_env of 4 single envs, train_sb3's
    default PPO settings (n_steps 256)."""
    import tempfile
    from pathlib import Path

    from experiments.train_sb3 import PPO_DEFAULTS, train

    steps = PPO_DEFAULTS["n_steps"]
    with tempfile.TemporaryDirectory() as d:
        s = train("proprio", n_envs * steps * rollouts, seed, Path(d) / "run", n_envs=n_envs,
                  progress=False, vec_env="sb3")
    return float(s["strides_per_s"])


def vector_figures(runs: int, seed: int, sizes=(1, 8, 32, 128, 512), ppo: bool = True) -> dict:
    """Every figure of the vector env's benchmark, each the median of ``runs`` runs (PPO:
    one run per arm), measured in this one process run."""

    med = statistics.median
    probe = gym.make_vec(ENV_ID, num_envs=1, vectorization_mode="vector_entry_point")
    out: dict = {"engine": probe.unwrapped.engine, "rates": {}}
    probe.close()
    reference_sizes = (1, 8)  # the reference loop beside it, for the kernel's speed-up
    for track in ("table1", "mixed"):
        rates = {n: [] for n in sizes}
        reference_rates = {n: [] for n in reference_sizes}
        single, sync, asyn = [], [], []
        for r in range(runs):  # interleaved: machine noise hits every N alike
            for n in sizes:
                rates[n].append(vector_rate(n, track, seed + r))
            for n in reference_sizes:
                reference_rates[n].append(vector_rate(n, track, seed + r, steps=1,
                                                      engine="reference"))
            single.append(single_rate(track, seed + r))
            sync.append(gym_vector_rate("sync", 8, track, seed + r))
            asyn.append(gym_vector_rate("async", 8, track, seed + r))
        out["rates"][track] = {
            "vector_env": {str(n): med(v) for n, v in rates.items()},
            "vector_env_reference_loop": {str(n): med(v) for n, v in reference_rates.items()},
            "single_env": med(single), "sync_vector_env_8": med(sync),
            "async_vector_env_8": med(asyn)}
    best = max(sizes, key=lambda n: out["rates"]["mixed"]["vector_env"][str(n)])
    two = sorted(two_process_rate(best, "mixed", seed + r, _steps_for(best))
                 for r in range(runs))
    total, split = two[(len(two) - 1) // 2]  # the median run (the lower of two middle ones)
    out["two_processes_mixed"] = {"num_envs_each": best, "robot_s_per_s": total,
                                  "per_process": split, "runs": [t for t, _ in two]}
    out["label_share"] = {str(n): med(label_share(n, "mixed", seed + r) for r in range(runs))
                          for n in (128, 512)}
    out["memory"] = memory_over(128, 1e6, "mixed", seed)
    if ppo:
        setting = {"n_envs": 1024, "n_steps": 4, "procs": 2, "rollouts": 3}
        out["ppo"] = {"setting": setting, **{
            arm: ppo_rate(arm, setting["n_envs"], setting["n_steps"], setting["procs"],
                          setting["rollouts"], seed) for arm in ("proprio", "label")}}
        out["ppo"]["sb3_make_vec_env_4_proprio"] = ppo_rate_sb3(seed)
    return out


def _vector_block(env, plan: np.ndarray) -> tuple[float, float, float]:
    """(robot-s, CPU s, wall s) of one vector step per row of ``plan`` (its actions)."""
    c, w, sim = time.process_time(), time.perf_counter(), 0.0
    for act in plan:
        *_, info = env.step(act)
        sim += float(info["sim_time"][info["_sim_time"]].sum())
    return sim, time.process_time() - c, time.perf_counter() - w


def _single_block(envs, plan: np.ndarray, discrete: bool) -> tuple[float, float, float]:
    """(robot-s, CPU s, wall s) of single env i playing plan[:, i] (reset at an end)."""
    c, w, sim = time.process_time(), time.perf_counter(), 0.0
    for act in plan:
        for i, e in enumerate(envs):
            *_, term, trunc, info = e.step(int(act[i]) if discrete else act[i])
            sim += info["sim_time"]
            if term or trunc:
                e.reset()
    return sim, time.process_time() - c, time.perf_counter() - w


def small_n_ratios(sizes=(1, 2, 4, 8), blocks: int = 15, seed: int = 0,
                   action_mode: str = "discrete", traces: bool = False,
                   label: bool = False) -> dict:
    """The vector env of N sub-envs against N single envs on the same tracks (the mixed
    track rotated by i for sub-env i), in alternating blocks of about 40 robot-strides each,
    in this one process: per N, the median over blocks of the ratio of robot-seconds per
    second (vector / single), by CPU time and by wall time. ``action_mode="continuous"``: a
    new random clock every stride and robot, the same for both (as a stochastic policy
    draws). ``traces``: the vector env also gives each sub-env's stride trace, as the single
    env always does (what the label wrapper turns on). ``label``: both with their terrain
    label wrappers and defaults (``VectorTerrainLabelObservation``, ``TerrainLabelObservation``)."""
    out: dict = {"sizes": list(sizes), "blocks": blocks, "action_mode": action_mode,
                 "traces": traces or label, "label": label, "N": {}}
    discrete = action_mode == "discrete"
    kw = {} if discrete else {"action_mode": action_mode}
    for n in sizes:
        venv = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point",
                            traces=traces, **kw, **track_kwargs("mixed", n))
        singles = [gym.make(ENV_ID, track=tr, **kw) for tr in _single_tracks("mixed", n)]
        if label:
            from wrappers import TerrainLabelObservation
            from wrappers.gym.vector_observation import VectorTerrainLabelObservation

            venv = VectorTerrainLabelObservation(venv)
            singles = [TerrainLabelObservation(e) for e in singles]
        venv.reset(seed=seed)
        for i, e in enumerate(singles):
            e.reset(seed=seed + i)
        rng = np.random.default_rng(seed)
        steps = max(5, 40 // n)

        def plan(k: int, n: int = n, rng=rng) -> np.ndarray:
            if discrete:
                return np.full((k, n), DEFAULT_ACTION)
            return rng.uniform(-1, 1, (k, n, 4)).astype(np.float32)

        warm = plan(1)  # warm-up: clock tables, caches; both at the same stride after it
        _vector_block(venv, warm)
        _single_block(singles, warm, discrete)
        cpu, wall = [], []
        for _ in range(blocks):
            p = plan(steps)
            v = _vector_block(venv, p)
            s = _single_block(singles, p, discrete)
            cpu.append((v[0] / v[1]) / (s[0] / s[1]))
            wall.append((v[0] / v[2]) / (s[0] / s[2]))
        venv.close()
        out["N"][str(n)] = {"cpu_ratio_median": statistics.median(cpu),
                            "wall_ratio_median": statistics.median(wall),
                            "cpu_ratio_range": [min(cpu), max(cpu)]}
    return out


def sb3_ratios(sizes=(1, 2, 4, 8), blocks: int = 15, seed: int = 0,
               action_mode: str = "discrete", arm: str = "label") -> dict:
    """``train_sb3.make_train_env``'s two VecEnvs of ``arm`` with N sub-envs, as SB3 steps
    them: the native vector env (``SB3VecEnv``) against SB3's ``make_vec_env`` of single envs
    (``DummyVecEnv``), the same sub-envs and seeds (so the same strides), the same actions, in
    alternating blocks of about 40 robot-strides in this one process: per N, the median over
    blocks of the ratio of steps per CPU-second (native / make_vec_env), which is the ratio of
    robot-seconds per second. ``action_mode="continuous"``: a new random clock every stride
    and robot."""
    from experiments.train_sb3 import make_train_env

    out: dict = {"sizes": list(sizes), "blocks": blocks, "action_mode": action_mode,
                 "sb3_arm": arm, "N": {}}
    discrete = action_mode == "discrete"
    kw = {} if discrete else {"action_mode": action_mode}
    for n in sizes:
        envs = {v: make_train_env(arm, n, seed, v, env_kwargs=kw) for v in ("native", "sb3")}
        for e in envs.values():
            e.reset()
        rng = np.random.default_rng(seed)
        steps = max(5, 40 // n)

        def plan(k: int, n: int = n, rng=rng) -> list[np.ndarray]:
            if discrete:
                return [np.full(n, DEFAULT_ACTION)] * k
            return list(rng.uniform(-1, 1, (k, n, 4)).astype(np.float32))

        warm = plan(1)[0]  # warm-up, the same action for both
        for e in envs.values():
            e.step(warm)
        ratios = []
        for _ in range(blocks):
            p, cpu = plan(steps), {}
            for v, e in envs.items():
                c = time.process_time()
                for act in p:
                    e.step(act)
                cpu[v] = time.process_time() - c
            ratios.append(cpu["sb3"] / cpu["native"])
        for e in envs.values():
            e.close()
        out["N"][str(n)] = {"cpu_ratio_median": statistics.median(ratios),
                            "cpu_ratio_range": [min(ratios), max(ratios)]}
    return out


def main(argv: list[str] | None = None) -> dict:
    import argparse

    from rhex_gym.results_io import check_writable, machine, write_json_atomic

    p = argparse.ArgumentParser(
        description="The vector env at small N against single envs in the same run "
                    "(the full vector figures: benchmark_env.py)",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--sizes", type=int, nargs="+", default=[1, 2, 4, 8], help="N [-]")
    p.add_argument("--blocks", type=int, default=15, help="alternating blocks per N [-]")
    p.add_argument("--seed", type=int, default=0, help="reset seed")
    p.add_argument("--action-mode", choices=["discrete", "continuous"], default="discrete",
                   help="discrete: every robot plays the default gait; continuous: a new "
                        "random clock every stride")
    with_traces = p.add_mutually_exclusive_group()
    with_traces.add_argument("--traces", action="store_true",
                             help="the vector env gives stride traces too (the single env "
                                  "always does)")
    with_traces.add_argument("--label", action="store_true",
                             help="both envs in their terrain label wrappers (defaults; "
                                  "they turn traces on, so not with --traces)")
    with_traces.add_argument("--sb3", choices=["proprio", "label"], default=None,
                             metavar="ARM",
                             help="train_sb3.py's VecEnvs of this arm (proprio or label), "
                                  "native against SB3's make_vec_env, as SB3 steps them")
    p.add_argument("--json", type=Path, default=None, help="write the figures here")
    a = p.parse_args(argv)
    if min(a.sizes) < 1:
        p.error(f"--sizes must all be >= 1, got {a.sizes}")
    if a.blocks < 1:
        p.error(f"--blocks must be >= 1, got {a.blocks}")
    if a.json:
        check_writable(a.json)
    if a.sb3:
        out = sb3_ratios(a.sizes, a.blocks, a.seed, a.action_mode, a.sb3)
    else:
        out = small_n_ratios(a.sizes, a.blocks, a.seed, a.action_mode, a.traces, a.label)
    out["machine"] = machine()
    for n, r in out["N"].items():
        what = "native / make_vec_env" if a.sb3 else "vector / single"
        wall = "" if a.sb3 else f", {r['wall_ratio_median']:.3f} (wall)"
        print(f"N = {n}: {what} robot-s per s = {r['cpu_ratio_median']:.3f} (CPU time){wall}; "
              f"CPU range {r['cpu_ratio_range'][0]:.2f}-{r['cpu_ratio_range'][1]:.2f}")
    if a.json:
        write_json_atomic(a.json, out)
    return out


if __name__ == "__main__":
    main()
