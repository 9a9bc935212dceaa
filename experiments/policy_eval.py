"""Play gait-choice policies over the evaluation tracks, many at once in the native vector env.

The evaluation tracks (``eval_tracks``), disjoint from training by construction:

- ``held_out``: random-preset tracks of seeds ``track.heldout_track_seed(k)`` = 2^30 + k
  (training draws its track seeds from [0, 2^30));
- ``mixed``: the fixed track through every ground;
- ``ood``: ``track.ood_track(k)`` (seed 2^31 + k): 1-3 m segments of grounds between the
  library's.

``play`` gives every policy every track once: one vector env of policies x tracks sub-envs,
each policy acting on its own block of sub-envs. A policy is an object with ``reset(tracks)``
and ``act(obs, x) -> actions`` (gait indices, or clocks in action units (k, 4) with
``action_mode="continuous"``; obs: its block's observations, x [m]: each body's x at the
stride's start).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from rhex_gym.bridge.arms import make_vec_arm
from rhex_gym.world.grounds import GROUNDS, TABLE1_STIFFNESS, ground_name
from rhex_gym.world.params import GRAVITY
from rhex_gym.world.track import heldout_track_seed, mixed_track, ood_track, track_from_seed

HELD_OUT_TRACKS = 50
OOD_TRACKS = 20


def eval_tracks(held_out: int = HELD_OUT_TRACKS, ood: int = OOD_TRACKS) -> list[tuple]:
    """[(set name, Track)] of the evaluation: ``held_out`` held-out random tracks, the mixed
    track, ``ood`` out-of-distribution tracks."""
    return ([("held_out", track_from_seed("random", heldout_track_seed(k)))
             for k in range(held_out)] + [("mixed", mixed_track())]
            + [("ood", ood_track(k)) for k in range(ood)])


def nearest_ground(segment) -> str:
    """The library ground a segment is, or the nearest one for grounds between them: slippery
    -> ice; a soil -> sand or mud by its hardening; compliant -> the nearest Table I
    stiffness in log k."""
    name = ground_name(segment)
    if name != "custom":
        return name
    if segment.friction is not None:
        return "ice"
    if segment.bearing is not None:
        sand, mud = GROUNDS["sand"]["hardening"], GROUNDS["mud"]["hardening"]
        return "sand" if abs(segment.hardening - sand) <= abs(segment.hardening - mud) else "mud"
    k = min(TABLE1_STIFFNESS, key=lambda s: abs(math.log(s / segment.stiffness)))
    return f"k{k:.0f}"


class FixedGait:
    """One action all the time: a gait index, or a clock in action units (continuous)."""

    def __init__(self, index):
        self.index = index

    def reset(self, tracks) -> None:
        self.n = len(tracks)

    def act(self, obs, x):
        return np.array([self.index] * len(obs))


class TruthPolicy:
    """The best action (``best``: ground name -> gait index, or clock in action units) for
    the true ground under the body ``lag`` stride starts ago (0: now), or ``preview`` [m]
    ahead of it."""

    def __init__(self, best: dict, lag: int = 0, preview: float = 0.0):
        self.best, self.lag, self.preview = best, lag, preview

    def reset(self, tracks) -> None:
        self.tracks, self.starts = tracks, deque(maxlen=self.lag + 1)

    def act(self, obs, x):
        self.starts.append(np.array(x))
        then = self.starts[0]
        return np.array([self.best[nearest_ground(t.segment_at(float(xi) + self.preview))]
                         for t, xi in zip(self.tracks, then, strict=True)])


class LabelPolicy:
    """The best action (gait index or clock) for the held label's ground, read from the
    observation's one-hot (``label_slice`` of it, slots named ``names``); ``fallback``
    before the first label."""

    def __init__(self, best: dict, names: list[str], label_slice: slice, fallback):
        self.best, self.names, self.sl, self.fallback = best, names, label_slice, fallback

    def reset(self, tracks) -> None:
        pass

    def act(self, obs, x):
        onehot = np.asarray(obs)[:, self.sl]
        out = np.array([self.fallback] * len(obs))
        has = onehot.max(axis=1) > 0.5
        for i in np.flatnonzero(has):
            out[i] = self.best.get(self.names[int(onehot[i].argmax())], self.fallback)
        return out


class LearnedPolicy:
    """A trained run's deterministic policy (``train_sb3.load_batch_policy``), with an
    optional observation ``transform(obs) -> obs`` (the ablations)."""

    def __init__(self, act, transform=None):
        self._act, self.transform = act, transform

    def reset(self, tracks) -> None:
        if hasattr(self.transform, "reset"):
            self.transform.reset(tracks)

    def act(self, obs, x):
        return self._act(obs if self.transform is None else self.transform(obs))


def play(arm: str, policies: list, tracks: list[tuple], seed: int = 0,
         max_strides: int | None = None, reset_options: dict | None = None,
         **env_kwargs) -> list[list[dict]]:
    """Every policy plays every track once (``arm``'s observation; episodes truncated after
    ``max_strides``, None: the registration's 1000); track j is reset with seed + j for every
    policy. ``reset_options``: of the first reset (e.g. ``{"robot": {...}}``: the robot of
    every episode played, and of the autoresets after it); ``env_kwargs``: of
    ``make_vec_arm`` (``label_table``, ``sensor``, ...).
    Returns, per policy, per track: return, distance [m], strides, energy / (M g) [m], cost of
    transport (energy / (M g distance)), fell, stalled, and the set name."""
    n_tracks = len(tracks)
    n = len(policies) * n_tracks
    extra = {} if max_strides is None else {"max_episode_steps": max_strides}
    env = make_vec_arm(arm, n, track=None, tracks=[t for _ in policies for _, t in tracks],
                       **extra, **env_kwargs)
    # paired: track j starts from the same reset noise (seed + j) for every policy
    obs, info = env.reset(seed=[seed + j for _ in policies for j in range(n_tracks)],
                          options=reset_options)
    weight = np.array([r.total_mass for r in env.unwrapped.vsim.robots]) * GRAVITY
    x0 = np.asarray(info["x"], float).copy()
    x = x0.copy()
    ret, energy = np.zeros(n), np.zeros(n)
    strides = np.zeros(n, int)
    fell, stalled, done = (np.zeros(n, bool) for _ in range(3))
    blocks = [slice(p * n_tracks, (p + 1) * n_tracks) for p in range(len(policies))]
    for p in policies:
        p.reset([t for _, t in tracks])
    # a sub-env whose episode has ended walks on (autoreset) until all have: with the clock
    # of the shortest period its strides cost the fewest substeps
    continuous = env_kwargs.get("action_mode") == "continuous"
    if continuous:  # the shortest period of the box
        idle, actions0 = np.array([-1.0, 0.0, 0.0, 0.0], np.float32), np.zeros((n, 4), np.float32)
    else:
        periods = [g.period for _, g in env.unwrapped.template.gait_library]
        idle, actions0 = int(np.argmin(periods)), np.zeros(n, np.int64)
    while not done.all():
        actions = actions0.copy()
        actions[:] = idle
        for p, b in zip(policies, blocks, strict=True):
            live_b = ~done[b][:, None] if continuous else ~done[b]
            actions[b] = np.where(live_b, p.act(obs[b], x[b]), idle)
        obs, r, term, trunc, info = env.step(actions)
        live = ~done  # NEXT_STEP: a sub-env resets only on the step after its end
        ret[live] += r[live]
        energy[live] += np.asarray(info["energy_total"])[live]
        strides[live] += 1
        x[live] = np.asarray(info["x"])[live]
        end = live & (np.asarray(term) | np.asarray(trunc))
        fell[end] = np.asarray(info["fell"])[end]
        stalled[end] = np.asarray(info["stalled"])[end]
        done |= end
    env.close()
    dist = x - x0
    out = []
    for b in blocks:
        rows = []
        for i, (where, _) in zip(range(b.start, b.stop), tracks, strict=True):
            rows.append({"set": where, "return": float(ret[i]), "distance": float(dist[i]),
                         "strides": int(strides[i]),
                         "energy_per_weight": float(energy[i] / weight[i]),
                         "cost_of_transport": float(energy[i] / (weight[i] * dist[i]))
                         if dist[i] > 0 else math.inf,
                         "fell": bool(fell[i]), "stalled": bool(stalled[i])})
        out.append(rows)
    return out
