"""``SB3VecEnv``: a Gymnasium 1.x vector env (e.g. the native ``BipedRHexVectorEnv``, bare or
under Gymnasium ``VectorWrapper``s) seen through Stable-Baselines3's ``VecEnv`` API.

SB3 conventions: ``step`` returns ``(obs, rewards float32, dones bool, infos list of N
dicts)``; a sub-env that ended is reset at once, its ``obs`` row is the first of the next
episode and ``infos[i]["terminal_observation"]`` the last of the ended one. Importing this
module needs stable-baselines3 (the ``train`` extra).
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv, VectorWrapper
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn

# Batched info keys that never go into infos[i]: the vector env's own bookkeeping (SB3 gets the
# end of an episode as "terminal_observation"); "stride" (the trace, large) only when asked for.
SKIPPED_INFO_KEYS = ("final_obs", "final_info", "stride")


class SB3VecEnv(VecEnv):
    """
    SB3 ``VecEnv`` adapter of a Gymnasium vector env ``venv`` (no copy, no subprocess).

    - Spaces and ``num_envs`` are ``venv``'s single-env spaces and ``num_envs``.
    - ``step_wait``: ``dones = terminated | truncated``; for each ended sub-env i,
      ``infos[i]["terminal_observation"]`` is its last observation and ``obs[i]`` the first of
      its next episode, ``reset_infos[i]`` that reset's info; every ``infos[i]`` has
      ``"TimeLimit.truncated"`` (truncated and not terminated), as in ``DummyVecEnv``.
      ``NEXT_STEP`` (and ``DISABLED``) venvs: the ended sub-envs are reset right after the step
      by ``venv.reset(options={"reset_mask": dones})``, which also cancels a pending
      ``NEXT_STEP`` autoreset; every wrapper of ``venv`` must honour ``reset_mask`` (stateless
      ``VectorObservationWrapper``s do). ``SAME_STEP`` venvs: the last observation and info
      are ``info["final_obs"]`` and ``info["final_info"]``.
    - ``infos[i]`` holds, of ``venv``'s batched info, every entry where its ``_key`` mask is
      set (``info_keys=None``, the default; but ``SKIPPED_INFO_KEYS``), or those named in
      ``info_keys``: Python scalars for 1-D arrays, row copies otherwise, dicts for nested
      dicts (``"gait"``, ``"terrain"``, ``"terrain_label"``). A name in ``info_keys`` that is
      not a key of the env's info at the first reset or step raises ``KeyError`` naming it.
    - Seeding follows SB3's ``VecEnv`` convention: ``reset()`` is unseeded (each sub-env
      draws fresh entropy) unless ``seed(s)`` was called before it, as SB3's ``DummyVecEnv``;
      then sub-env i is reset with seed s + i, the same as a single env reset with that seed.
      Seeds s, s+1, ... are passed as the int s (the venv seeds sub-env i with s + i), other
      lists as lists. ``set_options()`` must give one dict for all sub-envs (a Gymnasium
      vector env takes one).
    - ``get_attr`` / ``set_attr`` / ``env_method`` act on the first level of ``venv``'s
      wrapper chain (outermost first, ``venv.unwrapped`` last) that has the attribute: one
      object shared by all sub-envs, so the returned lists repeat one value per index and
      ``env_method`` calls the method once. ``env_is_wrapped`` is True where a Gymnasium
      ``VectorWrapper`` of that class is in the chain (sub-envs have no ``gym.Wrapper``).
    """

    def __init__(self, venv: VectorEnv, info_keys: Iterable[str] | None = None):
        if not isinstance(venv, VectorEnv):
            raise TypeError(f"SB3VecEnv wraps a gymnasium.vector.VectorEnv, got {type(venv)}")
        self.venv = venv
        mode = venv.metadata.get("autoreset_mode")
        try:
            mode = AutoresetMode(mode)
        except ValueError:
            raise ValueError(
                f"SB3VecEnv needs venv.metadata['autoreset_mode'] to be one of "
                f"{[m.value for m in AutoresetMode]}, got {mode!r}") from None
        self.autoreset_mode = mode
        self.info_keys = None if info_keys is None else tuple(info_keys)
        self._keys_checked = self.info_keys is None
        self._keys_seen: set[str] = set()
        self._steps_seen = 0
        self._actions: np.ndarray | None = None
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)

    # -- reset / step ---------------------------------------------------------------------
    def reset(self) -> VecEnvObs:
        obs, info = self.venv.reset(seed=self._seed_arg(), options=self._options_arg())
        self.reset_infos = self._unbatch(info)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("SB3VecEnv.step_wait() called without step_async()")
        actions, self._actions = self._actions, None
        obs, rewards, terminated, truncated, info = self.venv.step(actions)
        self._steps_seen += 1
        terminated = np.asarray(terminated, bool)
        truncated = np.asarray(truncated, bool)
        dones = terminated | truncated
        ended = np.flatnonzero(dones)
        reset_info: list[dict[str, Any]] = []
        if ended.size and self.autoreset_mode == AutoresetMode.SAME_STEP:
            infos = self._unbatch(info, ~dones)
            final = self._unbatch(info["final_info"], dones)
            for i in ended:
                infos[i] = final[i]
                infos[i]["terminal_observation"] = _copy(info["final_obs"][i])
            reset_info = self._unbatch(info, dones)
        else:
            infos = self._unbatch(info)
            if ended.size:
                last = [_row(obs, i) for i in ended]
                obs, reset_info = self.venv.reset(options={"reset_mask": dones.copy()})
                reset_info = self._unbatch(reset_info, dones)
                for i, o in zip(ended, last, strict=True):
                    infos[i]["terminal_observation"] = o
        for i in ended:
            self.reset_infos[i] = reset_info[i]
        for d, tr in zip(infos, (truncated & ~terminated).tolist(), strict=True):
            d["TimeLimit.truncated"] = tr
        return obs, np.asarray(rewards, np.float32), dones, infos

    def _seed_arg(self) -> int | list[int | None] | None:
        seeds = list(self._seeds)
        if all(s is None for s in seeds):
            return None
        if all(s is not None for s in seeds) and \
                all(int(s) == int(seeds[0]) + i for i, s in enumerate(seeds)):
            return int(seeds[0])
        return seeds

    def _options_arg(self) -> dict[str, Any] | None:
        opts = list(self._options)
        first = opts[0]
        if not any(opts):
            return None
        if not all(o is first or _equal(o, first) for o in opts):
            raise ValueError("SB3VecEnv: a Gymnasium vector env takes one options dict for all "
                             "sub-envs; set_options() got different ones")
        return dict(first)

    def _check_keys(self, info: dict[str, Any]) -> None:
        """After the first reset and step: every name of ``info_keys`` was a key of the info."""
        self._keys_seen |= set(info)
        if self._steps_seen >= 1:
            missing = [k for k in self.info_keys if k not in self._keys_seen]
            if missing:
                keys = sorted(k for k in self._keys_seen if not k.startswith("_"))
                raise KeyError(f"SB3VecEnv: info_keys {missing} are not keys of the env's "
                               f"info; its keys: {keys}")
            self._keys_checked = True

    def _unbatch(self, info: dict[str, Any], rows: np.ndarray | None = None) -> list[dict]:
        """The chosen entries of a batched info, one dict per sub-env (only ``rows``)."""
        if not self._keys_checked:
            self._check_keys(info)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        keys = self.info_keys if self.info_keys is not None else [
            k for k in info if not k.startswith("_") and k not in SKIPPED_INFO_KEYS]
        for key in keys:
            if key not in info:
                continue
            mask = info.get("_" + key)
            mask = np.ones(self.num_envs, bool) if mask is None else np.asarray(mask, bool)
            if rows is not None:
                mask = mask & rows
            idx = np.flatnonzero(mask).tolist()
            if not idx:
                continue
            value = info[key]
            if isinstance(value, dict):
                parts = {k: _pick(v, idx) for k, v in value.items() if not k.startswith("_")}
                for j, i in enumerate(idx):
                    infos[i][key] = {k: v[j] for k, v in parts.items()}
            else:
                for i, v in zip(idx, _pick(value, idx), strict=True):
                    infos[i][key] = v
        return infos

    def close(self) -> None:
        self.venv.close()

    # -- attributes -----------------------------------------------------------------------
    def _chain(self) -> list[VectorEnv]:
        chain, env = [], self.venv
        while isinstance(env, VectorWrapper):
            chain.append(env)
            env = env.env
        chain.append(env)
        return chain

    def _owner(self, name: str) -> VectorEnv:
        for env in self._chain():
            if hasattr(env, name):
                return env
        raise AttributeError(f"{type(self.venv.unwrapped).__name__} (and its wrappers) has "
                             f"no attribute {name!r}")

    def _count(self, indices: VecEnvIndices) -> int:
        return len(list(self._get_indices(indices)))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The vector env's attribute ``attr_name``, once per index (shared by all)."""
        return [getattr(self._owner(attr_name), attr_name)] * self._count(indices)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set the vector env's attribute (shared by all sub-envs, whatever ``indices``)."""
        try:
            owner = self._owner(attr_name)
        except AttributeError:
            owner = self.venv.unwrapped
        setattr(owner, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None,
                   **method_kwargs) -> list[Any]:
        """Call the vector env's method once; its result once per index."""
        result = getattr(self._owner(method_name), method_name)(*method_args, **method_kwargs)
        return [result] * self._count(indices)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper],
                       indices: VecEnvIndices = None) -> list[bool]:
        wrapped = any(isinstance(env, wrapper_class) for env in self._chain()[:-1])
        return [wrapped] * self._count(indices)

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            warnings.warn(f"The render mode is {self.render_mode}, but get_images() needs "
                          f"'rgb_array'", stacklevel=2)
            return [None] * self.num_envs
        return list(self.venv.render())


def _pick(value: Any, idx: list[int]) -> list[Any]:
    """``value``'s entries at ``idx``: Python scalars from a 1-D numeric array, row copies."""
    if isinstance(value, np.ndarray) and value.dtype != object:
        return value[idx].tolist() if value.ndim == 1 else [value[i].copy() for i in idx]
    return [value[i] for i in idx]


def _row(obs: VecEnvObs, i: int) -> Any:
    """A copy of sub-env i's observation in a batched observation."""
    if isinstance(obs, dict):
        return {k: _row(v, i) for k, v in obs.items()}
    if isinstance(obs, tuple):
        return tuple(_row(v, i) for v in obs)
    return np.array(obs[i])


def _copy(obs: Any) -> Any:
    if isinstance(obs, dict):
        return {k: _copy(v) for k, v in obs.items()}
    if isinstance(obs, tuple):
        return tuple(_copy(v) for v in obs)
    return np.array(obs)


def _equal(a: Any, b: Any) -> bool:
    try:
        return bool(a == b)
    except (TypeError, ValueError):  # e.g. numpy arrays in the options
        return False


__all__ = ["SKIPPED_INFO_KEYS", "SB3VecEnv"]
