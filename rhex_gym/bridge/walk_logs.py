"""The env's walks as joint logs (``wrappers.logs``' file format), with the labels the
terrain-label wrapper gave online (``rhex-gym log-walk``).

Each stride's trace (``info["stride"]``, 1 kHz) becomes its rows: time from the episode's
start [s], the clock phase [cycles], per leg the hip angle [rad] and speed [rad/s] with their
clock references (``.ref`` columns) and the torque [N m], the gait's clock parameters, and the
true ground under the body at the stride's start (``label``).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from ..world.grounds import ground_name

CHANNELS = ("hip_angle_1", "hip_angle_2", "hip_speed_1", "hip_speed_2", "torque_1", "torque_2")


def stride_rows(stride, t0: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t (n,), channels (n, 6), refs (n, 6)) of one stride trace starting at t0 [s]."""
    x = np.concatenate([stride["hip_angle"], stride["hip_speed"], stride["torque"]], axis=1)
    refs = np.full_like(x, np.nan)
    refs[:, 0:2] = stride["ref_angle"]
    refs[:, 2:4] = stride["ref_speed"]
    return t0 + stride["t"], x, refs


def walk_log(track: str = "table1", gait: str = "default", seed: int = 0,
             max_strides: int | None = None, table: str | None = None,
             env_kwargs: dict | None = None):
    """One episode with a fixed library gait under the terrain-label wrapper (static mode,
    ``table`` or the shipped default). Returns (JointLog, online), ``online`` a list per
    stride of the wrapper's ``info["terrain_label"]``. ``env_kwargs``: more arguments of the
    env (``robot``, ``sensor``, ...); the log holds what the encoders measured."""
    from wrappers import TerrainLabelObservation
    from wrappers.logs.io import JointLog

    env = gym.make("rhex_gym:BipedRHex-v2", track=track, gaits=[gait], **(env_kwargs or {}))
    env = TerrainLabelObservation(env, **({"table": table} if table else {}))
    env.reset(seed=seed)
    sim = env.unwrapped.sim
    ts, xs, refs, phases, gaits, grounds, online = [], [], [], [], [], [], []
    while max_strides is None or len(online) < max_strides:
        t0, x0 = sim.time, sim.body_x()
        _, _, term, trunc, info = env.step(0)
        stride = info["stride"]
        t, x, r = stride_rows(stride, t0)
        ground = ground_name(env.unwrapped.track.segment_at(x0))
        ts.append(t)
        xs.append(x)
        refs.append(r)
        phases.append(stride["phase"])
        gaits.append(np.repeat(stride["gait"][None], len(t), axis=0))
        grounds += [ground] * len(t)
        online.append(info["terrain_label"])
        if term or trunc:
            break
    env.close()
    log = JointLog(np.concatenate(ts), np.concatenate(xs), CHANNELS, np.concatenate(refs),
                   np.concatenate(phases), np.array(grounds), np.concatenate(gaits),
                   source=f"walk:{track}:{gait}:{seed}",
                   meta={"track": track, "gait": gait, "seed": seed})
    return log, online
