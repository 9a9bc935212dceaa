"""``VectorHistoryObservation``: the last H observations of each sub-env, flat, oldest first.

For a Gymnasium vector env what ``FlattenObservation(FrameStackObservation(env, H))`` is for a
single env (padding with the reset observation, Gymnasium's default ``padding_type="reset"``):
the same values, sub-env by sub-env. A sub-env's history restarts when it resets, whether by
``reset(options={"reset_mask": ...})`` or by the vector env's autoreset.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv, VectorWrapper
from gymnasium.vector.utils import batch_space


class VectorHistoryObservation(VectorWrapper):
    def __init__(self, env: VectorEnv, history: int):
        super().__init__(env)
        if isinstance(history, bool) or not isinstance(history, int) or history < 1:
            raise ValueError(f"history must be an int >= 1, got {history!r}")
        inner = env.single_observation_space
        if not isinstance(inner, spaces.Box) or len(inner.shape) != 1:
            raise TypeError(f"VectorHistoryObservation needs a flat Box, got {inner}")
        self.history = history
        self.single_observation_space = spaces.Box(np.tile(inner.low, history),
                                                   np.tile(inner.high, history),
                                                   dtype=inner.dtype)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._stack = np.zeros((self.num_envs, history, inner.shape[0]), inner.dtype)
        self._ended = np.zeros(self.num_envs, bool)

    def _restart(self, rows: np.ndarray, obs: np.ndarray) -> None:
        self._stack[rows] = obs[rows][:, None, :]

    def _flat(self) -> np.ndarray:
        return self._stack.reshape(self.num_envs, -1).copy()

    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        rows = np.ones(self.num_envs, bool)
        if options and "reset_mask" in options:
            rows = np.asarray(options["reset_mask"], bool)
        self._restart(rows, obs)
        self._ended[rows] = False
        return self._flat(), info

    def step(self, actions):
        obs, rewards, terminated, truncated, info = self.env.step(actions)
        mode = self.env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        restarted = self._ended if mode == AutoresetMode.NEXT_STEP else np.zeros_like(
            self._ended)
        self._stack[~restarted] = np.roll(self._stack[~restarted], -1, axis=1)
        self._stack[~restarted, -1] = obs[~restarted]
        self._restart(restarted, obs)
        ended = np.asarray(terminated | truncated, bool)
        if mode == AutoresetMode.SAME_STEP and ended.any():
            final = info["final_obs"].copy()
            for i in np.flatnonzero(ended):
                last = np.concatenate([self._stack[i, :-1], np.asarray(final[i])[None]])
                final[i] = last.reshape(-1)
            info = {**info, "final_obs": final}
            self._restart(ended, obs)
        self._ended = ended if mode == AutoresetMode.NEXT_STEP else np.zeros_like(ended)
        return self._flat(), rewards, terminated, truncated, info
