"""Simulated strides for the clock model (issue 34, ``wrappers.core.clock_model``).

Each episode walks a random track of the model's grounds (``grounds.GROUNDS``) under a
random continuous policy and records, per stride, what the wrapper will see: the stride's
binned channels (``clock_model.binned_channels``, from the *measured* trace when a sensor
model is on), its clock and the previous clock in action units, and, for training only, the
true ground (``info["ground"]``) and how many strides the robot has been on it.

Policies (``draw_episode``), so that the model does not learn one policy: a Gaussian around
a random mean clock (the mean uniform in [-s, s]^4 with s of 0.3, 0.6 or 1.0, sigma 0.1 or
uniform in 0.03-0.3 action units per stride), a clock held for the whole walk, or a clock
held for 3-10 strides at a time with small noise. Robot: nominal or drawn from
``variation.DEFAULT_VARIATION``; sensor: perfect or ``sensors.DEFAULT_SENSOR``, each half the
episodes. ``simulate_dataset`` runs episodes over processes.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from wrappers.core.clock_model import binned_channels, clock_action

from ..env import BipedRHexEnv
from ..world.gaits import CONTINUOUS_RANGES
from ..world.grounds import GROUNDS, ground_segment
from ..world.track import Segment, Track

K_STORE = 40  # phase bins stored per stride (a model may pool them)
ACTION_BOX = [(lo, hi) for _, lo, hi, _ in CONTINUOUS_RANGES]
EPISODE_STRIDES = 40
LAST_SEGMENT = 500.0  # [m]: the track never ends inside an episode
DATA_VERSION = 1  # of the simulated episodes (draw_episode, simulate_episode): a cache key


def draw_episode(rng: np.random.Generator, grounds: list[str], seed: int,
                 strides: int = EPISODE_STRIDES, sensor: bool | None = None,
                 variation: bool | None = None) -> dict:
    """One training episode's specification (plain values): the track's grounds and lengths,
    the policy, the sensor and robot variation switches and the env seed."""
    n_seg = int(rng.integers(1, 5))
    names, prev = [], None
    for _ in range(n_seg):
        choices = [g for g in grounds if g != prev]
        prev = choices[int(rng.integers(len(choices)))]
        names.append(prev)
    lengths = [float(rng.uniform(2.0, 10.0)) for _ in range(n_seg - 1)] + [LAST_SEGMENT]
    spread = float(rng.choice([0.3, 0.6, 0.6, 1.0]))
    kind = str(rng.choice(["gauss"] * 7 + ["held", "piecewise", "piecewise"]))
    sigma = 0.1 if rng.uniform() < 0.5 else float(rng.uniform(0.03, 0.3))
    return {"segments": list(zip(names, lengths, strict=True)),
            "mean": rng.uniform(-spread, spread, 4).tolist(), "spread": spread,
            "kind": kind, "sigma": sigma if kind == "gauss" else (0.0 if kind == "held" else
                                                                   0.03),
            "strides": int(strides), "seed": int(seed),
            "sensor": bool(rng.uniform() < 0.5) if sensor is None else bool(sensor),
            "variation": bool(rng.uniform() < 0.5) if variation is None else bool(variation)}


def episode_track(spec: dict) -> Track:
    """The episode's track: library grounds by name, or segment properties (a custom ground:
    a mapping with the segment's fields but its length)."""
    segs = []
    for ground, length in spec["segments"]:
        if isinstance(ground, str):
            segs.append(ground_segment(ground, length))
        else:
            segs.append(Segment(length=length, **ground))
    return Track(segs)


def simulate_episode(spec: dict) -> dict[str, np.ndarray]:
    """Walk one episode (``draw_episode``): per stride ``binned`` (T, K_STORE, 6) float32,
    ``clock`` and ``prev_clock`` (T, 4) [action units], ``ground`` (T,) the index in
    ``GROUNDS`` of ``info["ground"]`` (-1: another ground), ``on_ground`` (T,) the stride's
    count on that ground (1: the first), ``step`` (T,)."""
    env = BipedRHexEnv(track=episode_track(spec), action_mode="continuous",
                       sensor="default" if spec["sensor"] else None,
                       robot_variation="default" if spec["variation"] else None)
    rng = np.random.default_rng(spec["seed"] + 7919)
    env.reset(seed=spec["seed"])
    names = list(GROUNDS)
    mean = np.asarray(spec["mean"], np.float64)
    out = {k: [] for k in ("binned", "clock", "prev_clock", "ground", "on_ground", "step")}
    prev, last_ground, count = None, None, 0
    for t in range(spec["strides"]):
        if spec["kind"] == "piecewise" and t > 0 and rng.uniform() < 1.0 / 6.0:
            mean = rng.uniform(-spec["spread"], spec["spread"], 4)
        a = np.clip(mean + spec["sigma"] * rng.standard_normal(4), -1.0, 1.0)
        _, _, terminated, truncated, info = env.step(a.astype(np.float32))
        if info["diverged"]:
            break
        stride = info["stride"]
        clock = clock_action(stride["gait"], ACTION_BOX)
        ground = info["ground"]
        count = count + 1 if ground == last_ground else 1
        last_ground = ground
        out["binned"].append(binned_channels(stride, K_STORE).astype(np.float32))
        out["clock"].append(clock)
        out["prev_clock"].append(clock if prev is None else prev)
        out["ground"].append(names.index(ground) if ground in names else -1)
        out["on_ground"].append(count)
        out["step"].append(t)
        prev = clock
        if terminated or truncated:
            break
    env.close()
    n = len(out["step"])
    return {"binned": np.array(out["binned"], np.float32).reshape(n, K_STORE, 6),
            "clock": np.array(out["clock"], np.float32).reshape(n, 4),
            "prev_clock": np.array(out["prev_clock"], np.float32).reshape(n, 4),
            "ground": np.array(out["ground"], np.int8),
            "on_ground": np.array(out["on_ground"], np.int16),
            "step": np.array(out["step"], np.int16)}


def simulate_dataset(specs: list[dict], jobs: int | None = None, progress: bool = True
                     ) -> dict[str, np.ndarray]:
    """``simulate_episode`` of every spec (over ``jobs`` processes), concatenated, with
    ``episode`` (index into ``specs``), ``sensor`` and ``variation`` per stride."""
    jobs = jobs or os.cpu_count() or 1
    start = time.perf_counter()
    parts: list[dict] = []
    if jobs > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            for i, part in enumerate(pool.map(simulate_episode, specs, chunksize=8)):
                parts.append(part)
                if progress and (i + 1) % 200 == 0:
                    print(f"  {i + 1}/{len(specs)} episodes, "
                          f"{time.perf_counter() - start:.0f} s", flush=True)
    else:
        parts = [simulate_episode(s) for s in specs]
    out = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    lens = [len(p["step"]) for p in parts]
    out["episode"] = np.repeat(np.arange(len(specs)), lens).astype(np.int32)
    out["sensor"] = np.repeat([s["sensor"] for s in specs], lens).astype(bool)
    out["variation"] = np.repeat([s["variation"] for s in specs], lens).astype(bool)
    return out


def draw_specs(n: int, seed: int, grounds: list[str] | None = None, **kw) -> list[dict]:
    """``n`` episode specs from ``seed`` (env seeds seed * 100003 + i)."""
    rng = np.random.default_rng(seed)
    grounds = list(GROUNDS) if grounds is None else grounds
    return [draw_episode(rng, grounds, seed * 100003 + i, **kw) for i in range(n)]


def model_metadata(grounds: list[str]) -> dict:
    """What a clock model depends on, as ``clock_model.load_clock_model(expect=...)`` compares
    it: the nominal robot and simulation parameters, the action mode and box, the grounds
    (names in output order, with their segment properties), the sensor models and the robot
    variation it was trained across, the env id, and the versions of the code."""
    import dataclasses
    import importlib.metadata as md

    from .. import __version__
    from ..world.params import RobotParams, SimParams
    from ..world.sensors import DEFAULT_SENSOR
    from ..world.variation import DEFAULT_VARIATION

    try:
        torch_version = md.version("torch")
    except md.PackageNotFoundError:  # pragma: no cover - training needs torch
        torch_version = None
    return {"robot": dataclasses.asdict(RobotParams()), "sim": dataclasses.asdict(SimParams()),
            "action_mode": "continuous", "action_box": [list(b) for b in ACTION_BOX],
            "grounds": list(grounds), "ground_properties": {g: GROUNDS[g] for g in grounds},
            "sensors_trained": [None, dataclasses.asdict(DEFAULT_SENSOR)],
            "robot_variation_trained": {k: list(v) for k, v in DEFAULT_VARIATION.items()},
            "env_id": "BipedRHex-v2", "rhex_gym_version": __version__,
            "numpy_version": np.__version__, "torch_version": torch_version}


def cached_dataset(episodes: int, seed: int, jobs: int | None = None, cache=None,
                   log=print) -> dict[str, np.ndarray]:
    """``simulate_dataset(draw_specs(episodes, seed), jobs)``, read from / written to the
    directory ``cache`` (if given) as ``clock_data_v{DATA_VERSION}_seed{seed}_n{episodes}.npz``
    (the simulation is deterministic: a cached file holds what a new run would give, as long
    as the physics has not changed; delete the cache after any change to it)."""
    from pathlib import Path

    path = None if cache is None else \
        Path(cache) / f"clock_data_v{DATA_VERSION}_seed{seed}_n{episodes}.npz"
    if path is not None and path.exists():
        log(f"reading {episodes} simulated episodes (seed {seed}) from {path}")
        with np.load(path) as z:
            return {k: z[k] for k in z.files}
    log(f"simulating {episodes} episodes (seed {seed}) ...")
    data = simulate_dataset(draw_specs(episodes, seed), jobs)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp.npz")
        np.savez(tmp, **data)
        tmp.replace(path)
        log(f"wrote {path}")
    return data


def build_clock_model(out=None, episodes: int = 6000, val_episodes: int = 600, seed: int = 1,
                      jobs: int | None = None, hidden: tuple[int, ...] = (256, 256),
                      epochs: int = 40, pool: int = 2, data: dict | None = None,
                      val: dict | None = None, cache=None, threads: int = 1,
                      log=print):
    """Simulate ``episodes`` training and ``val_episodes`` validation episodes
    (``draw_specs``, seeds ``seed`` and ``seed + 1000``; or take ``data`` / ``val``; or read
    them from the directory ``cache``, ``cached_dataset``), train the net
    (``wrappers.core.clock_model_train``, torch), fit the filter on the validation episodes,
    and save the model to ``out`` (if given); ``threads``: torch's. Returns the
    ``ClockModel``."""
    from wrappers.core.clock_model import ClockModel
    from wrappers.core.clock_model_train import dataset_features, fit_filter, train_net

    start = time.perf_counter()
    grounds = list(GROUNDS)
    if data is None:
        data = cached_dataset(episodes, seed, jobs, cache, log)
    if val is None:
        val = cached_dataset(val_episodes, seed + 1000, jobs, cache, log)
    sim_seconds = time.perf_counter() - start
    keep = data["ground"] >= 0
    x = dataset_features(data, pool)[keep]
    y = data["ground"][keep].astype(np.int64)
    vkeep = val["ground"] >= 0
    log(f"training on {len(x)} strides ({x.shape[1]} features) ...")
    weights, mean, std, history = train_net(
        x, y, len(grounds), hidden, epochs, seed=seed, threads=threads,
        x_val=dataset_features(val, pool)[vkeep], y_val=val["ground"][vkeep], log=log)
    meta = model_metadata(grounds)
    meta.update({"k": K_STORE, "pool": pool, "hidden": list(hidden), "epochs": epochs,
                 "switch": 0.05, "beta": 1.0, "floor": 1e-3, "unknown_threshold": 0.0,
                 "train_strides": int(len(x)), "train_episodes": int(data["episode"].max() + 1),
                 "seed": seed})
    model = ClockModel(weights, mean, std, meta)
    fit = fit_filter(model, {k: v[vkeep] for k, v in val.items()}, log=log)
    model.metadata.update({
        "validation": {"per_stride": fit["per_stride"], "filtered": fit["best"]["accuracy"],
                       "last_epoch_val_accuracy": history["val_accuracy"][-1]},
        "build_seconds": {"simulation": sim_seconds, "training": history["seconds"],
                          "total": time.perf_counter() - start}})
    if out is not None:
        model.save(out)
        log(f"wrote {out}")
    return model
