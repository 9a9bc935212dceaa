"""``ProcessVectorEnv``: several native vector envs in worker processes, seen as one.

Each worker builds its own vector env (``env_fns[k]()``, e.g. a ``BipedRHexVectorEnv`` under
wrappers) and steps it when told; the workers step at the same time, one core each. The
sub-envs are numbered across workers in order (worker 0's first), so that ``reset(seed=s)``
seeds sub-env i with s + i, as one vector env of all of them would. ``info`` arrays are
concatenated along the sub-env axis (nested dicts too). Autoreset is the workers' own. An
error in one worker's step leaves the others a stride ahead: reset after an error.

Example:
    >>> from functools import partial
    >>> import gymnasium as gym
    >>> make = partial(gym.make_vec, "rhex_gym:BipedRHex-v2", num_envs=2,
    ...                vectorization_mode="vector_entry_point")
    >>> env = ProcessVectorEnv([make, make])
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape
    (4, 15)
    >>> env.close()
"""

from __future__ import annotations

import multiprocessing
import traceback
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from gymnasium.vector import VectorEnv
from gymnasium.vector.utils import batch_space


def _worker(make: Callable[[], VectorEnv], pipe) -> None:
    """Build the env, then answer commands until "close"; an exception is sent back (and the
    worker goes on: a bad action leaves the env usable)."""
    env = None
    try:
        env = make()
        pipe.send(("ok", (env.num_envs, env.single_observation_space, env.single_action_space,
                          dict(env.metadata))))
    except Exception as e:  # noqa: BLE001 - sent to the parent, which raises it
        pipe.send(("error", (type(e).__name__, str(e), traceback.format_exc())))
        return
    while True:
        try:
            cmd, arg = pipe.recv()
        except (KeyboardInterrupt, EOFError):  # pragma: no cover - parent gone
            return
        try:
            if cmd == "step":
                out = env.step(arg)
            elif cmd == "reset":
                out = env.reset(**arg)
            elif cmd == "call":
                name, args, kwargs = arg
                value = getattr(env, name)
                out = value(*args, **kwargs) if callable(value) else value
            elif cmd == "close":
                env.close()
                pipe.send(("ok", None))
                return
            else:  # pragma: no cover - a programming error in the parent
                raise ValueError(f"unknown command {cmd!r}")
            pipe.send(("ok", out))
        except Exception as e:  # noqa: BLE001 - sent to the parent, which raises it
            pipe.send(("error", (type(e).__name__, str(e), traceback.format_exc())))


def concat_info(parts: Sequence[dict], sizes: Sequence[int]) -> dict:
    """The workers' info dicts as one: arrays concatenated over sub-envs, a key missing in a
    worker filled (and masked) there."""
    keys: list[str] = []
    for p in parts:
        keys += [k for k in p if k not in keys]
    out = {}
    for k in keys:
        values = [p.get(k) for p in parts]
        ref = next(v for v in values if v is not None)
        if isinstance(ref, dict):
            out[k] = concat_info([v if v is not None else {} for v in values], sizes)
            continue
        ref = np.asarray(ref)
        filled = [np.asarray(v) if v is not None else
                  (np.zeros((n, *ref.shape[1:]), ref.dtype) if ref.dtype != object
                   else np.full(n, None, object)) for v, n in zip(values, sizes, strict=True)]
        out[k] = np.concatenate(filled)
    return out


class ProcessVectorEnv(VectorEnv):
    """``env_fns``: picklable callables, each returning a Gymnasium vector env (all with the
    same spaces and autoreset mode). ``context``: the multiprocessing start method."""

    def __init__(self, env_fns: Sequence[Callable[[], VectorEnv]], context: str = "spawn"):
        if len(env_fns) < 1:
            raise ValueError("ProcessVectorEnv needs at least one env_fn")
        ctx = multiprocessing.get_context(context)
        self._pipes, self._procs = [], []
        for make in env_fns:
            parent, child = ctx.Pipe()
            proc = ctx.Process(target=_worker, args=(make, child), daemon=True)
            proc.start()
            child.close()
            self._pipes.append(parent)
            self._procs.append(proc)
        self._closed = False
        heads = self._gather()
        self.sizes = [h[0] for h in heads]
        self.num_envs = int(sum(self.sizes))
        self.single_observation_space, self.single_action_space = heads[0][1], heads[0][2]
        for h in heads[1:]:
            if (h[1], h[2]) != (heads[0][1], heads[0][2]):
                self.close()
                raise ValueError("ProcessVectorEnv: the workers' envs have different spaces")
        self.metadata = heads[0][3]
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._offsets = np.cumsum([0] + self.sizes)

    def _gather(self, pipes=None) -> list:
        out, error = [], None
        for pipe in pipes if pipes is not None else self._pipes:
            try:
                status, value = pipe.recv()
            except (EOFError, ConnectionError) as e:
                raise RuntimeError("ProcessVectorEnv: a worker process died (with the 'spawn' "
                                   "start method, the script that makes this env needs an "
                                   "`if __name__ == '__main__':` guard)") from e
            if status == "error" and error is None:
                error = value
            out.append(value)
        if error is not None:
            name, msg, tb = error
            raise RuntimeError(f"ProcessVectorEnv worker failed: {name}: {msg}\n{tb}")
        return out

    def _slices(self):
        return [slice(a, b) for a, b in zip(self._offsets[:-1], self._offsets[1:], strict=True)]

    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None):
        super().reset(seed=seed if isinstance(seed, (int, np.integer)) else None)
        mask = None
        if options and "reset_mask" in options:
            mask = np.asarray(options["reset_mask"])
            if mask.dtype != np.bool_ or mask.shape != (self.num_envs,):
                raise TypeError(f"options['reset_mask'] must be a bool array of shape "
                                f"({self.num_envs},), got {mask.dtype} {mask.shape}")
            if not mask.any():
                raise ValueError("options['reset_mask'] resets no sub-env (all False)")
        asked = []
        for k, sl in enumerate(self._slices()):
            if mask is not None and not mask[sl].any():
                continue
            if isinstance(seed, (int, np.integer)):
                s = int(seed) + int(self._offsets[k])
            elif seed is None:
                s = None
            else:
                s = list(seed)[sl]
            opts = dict(options or {})
            if mask is not None:
                opts["reset_mask"] = mask[sl].copy()
            if opts.get("track_seeds") is not None:  # one per sub-env: this worker's share
                opts["track_seeds"] = list(opts["track_seeds"])[sl]
            if isinstance(opts.get("robot"), (list, tuple)):  # the same for robots
                opts["robot"] = list(opts["robot"])[sl]
            self._pipes[k].send(("reset", {"seed": s, "options": opts or None}))
            asked.append(k)
        results = dict(zip(asked, self._gather([self._pipes[k] for k in asked]), strict=True))
        if not hasattr(self, "_obs"):
            self._obs = np.zeros(self.observation_space.shape, self.observation_space.dtype)
        infos = []
        for k, sl in enumerate(self._slices()):
            if k in results:
                self._obs[sl] = results[k][0]
                infos.append(results[k][1])
            else:
                infos.append({})
        return self._obs.copy(), concat_info(infos, self.sizes)

    def step(self, actions):
        actions = np.asarray(actions)
        if actions.shape[:1] != (self.num_envs,):
            raise ValueError(f"actions must have shape {self.action_space.shape}, got "
                             f"{actions.shape}")
        for pipe, sl in zip(self._pipes, self._slices(), strict=True):
            pipe.send(("step", actions[sl]))
        parts = self._gather()
        obs = np.concatenate([p[0] for p in parts])
        self._obs = obs
        return (obs.copy(), np.concatenate([p[1] for p in parts]),
                np.concatenate([p[2] for p in parts]), np.concatenate([p[3] for p in parts]),
                concat_info([p[4] for p in parts], self.sizes))

    def call(self, name: str, *args: Any, **kwargs: Any) -> list:
        """``getattr(env, name)(*args, **kwargs)`` (or the attribute) in every worker."""
        for pipe in self._pipes:
            pipe.send(("call", (name, args, kwargs)))
        return self._gather()

    def close_extras(self, **kwargs: Any) -> None:
        if self._closed:
            return
        self._closed = True
        for pipe, proc in zip(self._pipes, self._procs, strict=True):
            try:
                if proc.is_alive():
                    pipe.send(("close", None))
                    pipe.recv()
            except (BrokenPipeError, EOFError):  # pragma: no cover - worker already gone
                pass
            proc.join(timeout=10)
            if proc.is_alive():  # pragma: no cover
                proc.terminate()
            pipe.close()
