"""What the terrain label costs per stride against what the env costs to simulate the stride.

    python experiments/benchmark_label.py [--runs 5] [--strides 200] [--seed 0]
        [--model FILE] [--no-clock-model] [--json results/continuous_label_benchmark.json]

One run: ``TerrainLabelObservation(gym.make("BipedRHex-v2", action_mode="continuous",
track="mixed"))`` with its defaults (today's classifier and the clock model), walked by a
Gaussian policy (sigma 0.1 around a random mean clock) for ``--strides`` strides. A timing
layer between the wrapper and the env measures the env's step (the stride's simulation and
its info); the label's cost is the wrapper's step less that. Also the clock model's own part
(``CombinedLabel.update``). Each figure is the median over strides of a run, then the median
over ``--runs`` runs (all in this one process). Target: label <= a quarter of the env's.
``--no-clock-model``: today's label alone, for comparison. The figures move with the load
of a shared machine (the Python part more than the compiled stride): compare runs made
side by side.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import rhex_gym  # noqa: E402, F401
from rhex_gym.results_io import machine, write_json_atomic  # noqa: E402
from wrappers import TerrainLabelObservation  # noqa: E402


class Timed(gym.Wrapper):
    """Records the wall time of each inner step."""

    def __init__(self, env):
        super().__init__(env)
        self.times: list[float] = []

    def step(self, action):
        t0 = time.perf_counter()
        out = self.env.step(action)
        self.times.append(time.perf_counter() - t0)
        return out


def one_run(strides: int, seed: int, model: Path | bool | None = None) -> dict:
    """One run; ``model``: the clock model (None: the shipped one; False: none, today's
    label alone)."""
    timed = Timed(gym.make("rhex_gym:BipedRHex-v2", action_mode="continuous", track="mixed"))
    env = TerrainLabelObservation(timed, **({} if model is None else {"clock_model": model}))
    clock_times: list[float] = [0.0]
    if env.clock_label is not None:
        inner_update = env.clock_label.update

        def timed_update(lab, stride):
            t0 = time.perf_counter()
            out = inner_update(lab, stride)
            clock_times.append(time.perf_counter() - t0)
            return out

        env.clock_label.update = timed_update
        clock_times.clear()
    rng = np.random.default_rng(seed)
    mean = rng.uniform(-0.6, 0.6, 4)
    env.reset(seed=seed)
    total = []
    for _ in range(strides):
        a = np.clip(mean + 0.1 * rng.standard_normal(4), -1, 1).astype(np.float32)
        t0 = time.perf_counter()
        _, _, term, trunc, _ = env.step(a)
        total.append(time.perf_counter() - t0)
        if term or trunc:
            env.reset()
    inner = np.array(timed.times)
    label = np.array(total) - inner
    return {"env_stride_ms": 1e3 * float(np.median(inner)),
            "label_ms": 1e3 * float(np.median(label)),
            "clock_model_ms": 1e3 * float(np.median(clock_times))}


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--strides", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--model", type=Path, default=None,
                   help="clock model file (default: the shipped one)")
    p.add_argument("--no-clock-model", action="store_true",
                   help="today's label alone (clock_model=False), for comparison")
    p.add_argument("--json", type=Path, default=Path("results/continuous_label_benchmark.json"))
    a = p.parse_args(argv)
    model = False if a.no_clock_model else a.model
    runs = [one_run(a.strides, a.seed + r, model) for r in range(a.runs)]
    med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
    out = {"runs": runs, "median": med, "ratio": med["label_ms"] / med["env_stride_ms"],
           "target_met": med["label_ms"] <= 0.25 * med["env_stride_ms"],
           "config": {k: str(v) for k, v in vars(a).items()}, "machine": machine()}
    print(f"env stride {med['env_stride_ms']:.3f} ms, label {med['label_ms']:.3f} ms (clock "
          f"model {med['clock_model_ms']:.3f} ms): label / stride = {out['ratio']:.3f} "
          f"(target <= 0.25), medians of {a.runs} runs of {a.strides} strides")
    write_json_atomic(a.json, out)
    print(f"wrote {a.json}")
    return out


if __name__ == "__main__":
    main()
