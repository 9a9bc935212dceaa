"""Simulator speed: simulated seconds per wall second of BipedRHex-v2 at step().

    python experiments/benchmark_env.py [--runs 7] [--strides 100] [--seed 0] [--json OUT]
        [--vector-runs 3] [--no-vector] [--no-ppo]

Measures the whole stride at ``env.step()`` (substeps, observation and ``info``), the median
of several runs; the stride kernel against the reference loop (same physics, bit-identical
results) in the same run; and Gymnasium's BipedalWalker-v3 when Box2D is installed
(``pip install box2d``), also in the same run.

The native vector env (``experiments/benchmark_vector_env.py``), in the same run: simulated
robot-seconds per wall-second for N = 1, 8, 32, 128 and 512 on Table I and on the mixed track
(sub-env i on the mixed track rotated by i segments, so that all its grounds are underfoot from
the first stride), on the stride kernel and, at N = 1 and 8, the reference loop, beside
the single env and Gymnasium's Sync/AsyncVectorEnv of 8 single envs on the same tracks; two
processes of the vector env at once; the label wrapper's share of a
labelled step; resident memory over 10^6 robot-substeps; PPO training strides/s of
``train_sb3.py`` for the proprio and label arms (1024 sub-envs in 2 processes, rollouts of 4
strides per sub-env, 3 rollouts).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym  # noqa: E402

import rhex_gym  # noqa: E402,F401
from rhex_gym.results_io import machine, write_json_atomic  # noqa: E402


def rhex_rate(strides: int, seed: int, engine: str = "kernel") -> tuple[float, float]:
    """(simulated s per wall s at step(), us per substep) of the single env on ``engine``."""
    env = gym.make("rhex_gym:BipedRHex-v2", track="uniform:15000", engine=engine).unwrapped
    env.reset(seed=seed)
    t0 = time.perf_counter()
    sim_time = 0.0
    for _ in range(strides):
        _, _, term, trunc, info = env.step(env.default_action)
        sim_time += info["gait"]["period"]
        if term or trunc:
            env.reset()
    wall = time.perf_counter() - t0
    n_sub = sim_time / env.sim_params.dt
    return sim_time / wall, wall / n_sub * 1e6


def classifier_costs(seed: int, strides: int = 60) -> dict[str, float]:
    """us per stride: the full static classifier update (shipped all-grounds table, 8 entries
    per gait; median of 7 passes over 60 strides, each after ``reset()``, as the wrapper
    resets its classifier each episode: the gait's fit, once per process, is left out), and
    what ``unknown=True`` adds to it (interleaved passes); marker + Eq. 9 against 25 entries;
    and the wrapper's share of a wrapped env step."""
    import numpy as np

    from wrappers import TerrainLabelObservation
    from wrappers.core.classifier import TerrainClassifier
    from wrappers.core.markers import marker_distances, stride_marker
    from wrappers.core.table import MarkerTable
    from wrappers.gym.observation import DEFAULT_TABLE

    table = MarkerTable.load(DEFAULT_TABLE)
    env = gym.make("rhex_gym:BipedRHex-v2", track="table1")
    env.reset(seed=seed)
    traces = [env.step(0)[4]["stride"] for _ in range(strides)]
    runs: dict[bool, list[float]] = {False: [], True: []}  # by unknown=
    clfs = {u: TerrainClassifier(table, unknown=u) for u in runs}
    for clf in clfs.values():
        for tr in traces:  # the first walk fits the gait's entries, once
            clf.update(tr)
    for _ in range(7):  # median of 7 walks through the same strides, each from a reset
        for u, clf in clfs.items():
            clf.reset()
            t0 = time.perf_counter()
            for tr in traces:
                clf.update(tr)
            runs[u].append((time.perf_counter() - t0) / strides * 1e6)
    update_us = statistics.median(runs[False])
    unknown_extra = statistics.median(b / a - 1.0 for a, b in zip(runs[False], runs[True],
                                                                   strict=True))
    all_markers = np.array([e.marker for e in table.entries[:25]])  # a 25-entry table
    t0 = time.perf_counter()
    for tr in traces:
        int(np.argmin(marker_distances(stride_marker(tr, table.k), all_markers)))
    match25_us = (time.perf_counter() - t0) / strides * 1e6
    plain = gym.make("rhex_gym:BipedRHex-v2", track="table1")
    wrapped = TerrainLabelObservation(gym.make("rhex_gym:BipedRHex-v2", track="table1"))
    costs = {"plain": [], "wrapped": []}
    for rep in range(10):  # interleaved
        for name, e in (("plain", plain), ("wrapped", wrapped)):
            e.reset(seed=seed + rep)
            t0 = time.perf_counter()
            for _ in range(40):
                e.step(0)
            costs[name].append(time.perf_counter() - t0)
    overhead = statistics.median(w / p - 1 for w, p in zip(costs["wrapped"], costs["plain"],
                                                            strict=True))
    return {"classifier_update_us": update_us, "unknown_test_extra_fraction": unknown_extra,
            "marker_and_eq9_vs_25_entries_us": match25_us,
            "wrapper_overhead_fraction": overhead, "table_entries": len(all_markers)}


def walker_rate(steps: int, seed: int) -> float | None:
    try:
        env = gym.make("BipedalWalker-v3")
    except Exception:  # noqa: BLE001 - Box2D missing
        return None
    env.reset(seed=seed)
    env.action_space.seed(seed)
    dt = 1.0 / env.metadata.get("render_fps", 50)
    t0 = time.perf_counter()
    for _ in range(steps):
        *_, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
    return steps * dt / (time.perf_counter() - t0)


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--runs", type=int, default=7, help="repetitions (median reported)")
    p.add_argument("--strides", type=int, default=100, help="strides per run")
    p.add_argument("--seed", type=int, default=0, help="seed of the resets (run r: seed + r)")
    p.add_argument("--json", type=Path, default=None, help="write the figures here (JSON)")
    p.add_argument("--vector-runs", type=int, default=3,
                   help="repetitions of each vector-env figure (median reported)")
    p.add_argument("--no-vector", action="store_true", help="skip the vector env")
    p.add_argument("--no-ppo", action="store_true", help="skip the PPO training figures")
    args = p.parse_args(argv)
    if args.runs < 1 or args.strides < 1 or args.vector_runs < 1:
        p.error(f"--runs, --strides and --vector-runs must be >= 1, got {args.runs}, "
                f"{args.strides}, {args.vector_runs}")

    fast, ref, walker, ratio = [], [], [], []  # kernel, reference loop
    for r in range(args.runs):  # interleaved, so that machine noise hits all alike
        fast.append(rhex_rate(args.strides, args.seed + r))
        ref.append(rhex_rate(max(5, args.strides // 20), args.seed + r, engine="reference"))
        w = walker_rate(args.strides * 30, args.seed + r)
        if w is not None:  # (a failed make can succeed on a second try: pair run by run)
            walker.append(w)
            ratio.append(fast[-1][0] / w)
    med = statistics.median
    clf = classifier_costs(args.seed)
    out = {
        **clf,
        "rhex_realtime_factor": med(x for x, _ in fast),
        "rhex_us_per_substep_at_step": med(u for _, u in fast),
        # the classifier's cost in env substeps of the same run: robust to the machine's speed
        "classifier_update_in_env_substeps": clf["classifier_update_us"] / med(u for _, u in fast),
        "reference_us_per_substep_at_step": med(u for _, u in ref),
        "reference_realtime_factor": med(x for x, _ in ref),
        "kernel_speedup_over_reference": med(p[1] / k[1] for k, p in zip(fast, ref,
                                                                          strict=True)),
        "bipedal_walker_realtime_factor": med(walker) if walker else None,
        # per run, both measured within seconds of each other: robust to the machine's drift
        "rhex_over_bipedal_walker": med(ratio) if ratio else None,
        "runs": args.runs, "strides_per_run": args.strides, "dt_s": 0.0005,
        "machine": machine(),
    }
    m = out["machine"]
    build = {True: "shared libpython", False: "static", None: "build unknown"}[
        m["libpython_shared"]]
    print(f"interpreter: Python {m['python']} from {m['base_prefix']} ({build})")
    print(f"BipedRHex-v2, one env, whole step(): {out['rhex_realtime_factor']:.0f}x real time "
          f"({out['rhex_us_per_substep_at_step']:.2f} us per 0.5 ms substep), "
          f"median of {args.runs} runs")
    print(f"the same on the reference loop: {out['reference_us_per_substep_at_step']:.1f} us "
          f"({out['reference_realtime_factor']:.0f}x); the kernel is "
          f"{out['kernel_speedup_over_reference']:.0f}x faster")
    print(f"classifier: {clf['classifier_update_us']:.0f} us per stride (static, Eq. 9; the "
          f"time of {out['classifier_update_in_env_substeps']:.1f} env substeps in this run; "
          f"unknown=True adds {100 * clf['unknown_test_extra_fraction']:.0f}%); "
          f"marker + Eq. 9 against {clf['table_entries']} entries "
          f"{clf['marker_and_eq9_vs_25_entries_us']:.0f} us; TerrainLabelObservation adds "
          f"{100 * clf['wrapper_overhead_fraction']:.1f}% to a step")
    if walker:
        print(f"BipedalWalker-v3 (Box2D), same run: {out['bipedal_walker_realtime_factor']:.0f}x "
              f"real time; BipedRHex-v2 / BipedalWalker-v3, run by run: "
              f"{out['rhex_over_bipedal_walker']:.2f} (median)")
    else:
        print("BipedalWalker-v3: Box2D not installed (pip install box2d), skipped")
    if not args.no_vector:
        from experiments.benchmark_vector_env import vector_figures

        vec = vector_figures(args.vector_runs, args.seed, ppo=not args.no_ppo)
        out["vector"] = vec
        print_vector(vec, args.vector_runs)
    if args.json:
        write_json_atomic(args.json, out)
    return out


def print_vector(vec: dict, runs: int) -> None:
    print(f"native vector env ({vec['engine']}), robot-s simulated per wall-s "
          f"(median of {runs}):")
    for track, r in vec["rates"].items():
        cells = ", ".join(f"N={n}: {v:.0f}" for n, v in r["vector_env"].items())
        ref_cells = ", ".join(f"N={n}: {v:.0f}"
                              for n, v in r["vector_env_reference_loop"].items())
        print(f"  {track}: {cells}; reference loop {ref_cells}; single env "
              f"{r['single_env']:.0f}, SyncVectorEnv(8) {r['sync_vector_env_8']:.0f}, "
              f"AsyncVectorEnv(8) {r['async_vector_env_8']:.0f}")
    two = vec["two_processes_mixed"]
    print(f"  two processes of N={two['num_envs_each']} on the mixed track: "
          f"{two['robot_s_per_s']:.0f} ({' + '.join(f'{x:.0f}' for x in two['per_process'])})")
    print("  label wrapper's share of a labelled step (mixed): " + ", ".join(
        f"N={n}: {100 * v:.1f}%" for n, v in vec["label_share"].items()))
    m = vec["memory"]
    print(f"  resident memory over {m['robot_substeps']:.3g} robot-substeps (N={m['num_envs']}): "
          f"{m['rss_mb_start']:.0f} -> {m['rss_mb_half']:.0f} -> {m['rss_mb_end']:.0f} MB")
    if "ppo" in vec:
        st = vec["ppo"]["setting"]
        print(f"  PPO in train_sb3.py ({st['n_envs']} sub-envs, {st['procs']} processes, "
              f"n_steps {st['n_steps']}): proprio {vec['ppo']['proprio']:.0f}, label "
              f"{vec['ppo']['label']:.0f} env strides/s; SB3's make_vec_env of 4 single envs "
              f"(proprio, n_steps 256): {vec['ppo']['sb3_make_vec_env_4_proprio']:.0f}")


if __name__ == "__main__":
    main()
