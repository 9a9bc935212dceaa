"""``VectorTerrainLabelObservation``: the terrain label for the native vector env.

The same features as ``TerrainLabelObservation`` (see there), with one classifier per sub-env:
cleared when that sub-env resets, fed each stride's ``StrideTrace``.
"""

from __future__ import annotations

from operator import attrgetter
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv, VectorWrapper
from gymnasium.vector.utils import batch_space

from ..core.classifier import TerrainClassifier
from ..core.clock_model import CombinedLabel, resolve_clock_model
from ..core.features import StrideFeatures, batch_features
from ..core.table import MarkerTable, gait_key
from .observation import (
    DEFAULT_MAX_TERRAINS,
    LabelClock,
    check_episode_robot,
    check_label_args,
    empty_label,
    label_rows,
    label_space,
    resolve_table,
    slot_ids,
    terrain_names,
)


class VectorTerrainLabelObservation(VectorWrapper):
    """Appends each sub-env's terrain label to its observation (flat ``Box``).

    Args are those of ``TerrainLabelObservation`` (``table``, ``mode``, ``matcher``,
    ``max_terrains``, ``dynamic_memory``, ``label_age``, ``unknown``, ``simulate_clocks``,
    ``clock_model``: one filter per sub-env over one shared model); the observation is
    always flat.
    It turns on the vector env's ``traces`` (the classifier reads each stride's trace,
    nothing else).
    ``info["terrain_label"]``: a dict of arrays ``held_label``, ``name`` (the held label's
    ground name, "" before the first label: the first steady stride, or with a clock model
    the first stride), ``steady``, ``d``, ``margin``, ``estimate``, ``stride_label``,
    ``unknown``, ``extrapolated``, each as the single wrapper's key of that name
    (``TerrainLabelObservation``), and with a clock model ``source`` (str per sub-env:
    "table", "clock_model", "held"), with the mask ``_terrain_label``: the sub-envs that
    strode. A sub-env that did not stride (it reset) holds -1, "", False and 0.0 there (not
    a label: read the mask). ``terrain_names`` names the one-hot slots.
    In static mode the sub-envs share one table and its fitted matchers.

    Example:
        >>> import gymnasium as gym
        >>> from wrappers.gym.vector_observation import VectorTerrainLabelObservation
        >>> env = VectorTerrainLabelObservation(gym.make_vec(
        ...     "rhex_gym:BipedRHex-v2", num_envs=4, vectorization_mode="vector_entry_point"))
        >>> obs, info = env.reset(seed=0)
        >>> obs.shape
        (4, 29)
    """

    def __init__(self, env: VectorEnv, table: MarkerTable | str | Path | None = None,
                 mode: str = "static", matcher: str = "template",
                 max_terrains: int = DEFAULT_MAX_TERRAINS, dynamic_memory: bool = False,
                 label_age: bool = True, unknown: bool = False,
                 simulate_clocks: bool | None = None, clock_model=None):
        super().__init__(env)
        base = env.unwrapped
        if not hasattr(base, "traces"):
            raise TypeError("VectorTerrainLabelObservation needs the native BipedRHex vector "
                            "env (gym.make_vec(..., vectorization_mode='vector_entry_point')); "
                            f"got {type(base).__name__}. For Gymnasium's Sync/AsyncVectorEnv "
                            "wrap each env in TerrainLabelObservation instead.")
        inner = env.single_observation_space
        if not isinstance(inner, spaces.Box) or len(inner.shape) != 1:
            raise TypeError("VectorTerrainLabelObservation needs a flat Box observation space, "
                            f"got {inner}")
        check_label_args(mode, max_terrains, unknown)
        base.traces = True
        self.mode = mode
        self.dynamic_memory = bool(dynamic_memory)
        self._check_robot = not isinstance(table, MarkerTable) and mode == "static"
        table = resolve_table(base, table, mode)
        n = self.num_envs
        from rhex_gym.bridge.clock_entries import clock_entries_for  # simulates clocks

        self.clock_entries = clock_entries_for(base, table, simulate_clocks) \
            if mode == "static" else None  # one table: each clock simulated once
        self.classifiers = []
        for _ in range(n):
            c = TerrainClassifier(table if mode == "static" else _copy_table(table),
                                  mode=mode, matcher=matcher,
                                  max_terrains=max_terrains if mode == "dynamic" else None,
                                  unknown=unknown, complete_gait=self.clock_entries)
            if mode == "static" and self.classifiers:
                c._matchers = self.classifiers[0]._matchers  # one table: fit once
            self.classifiers.append(c)
        self.terrain_ids = slot_ids(table, mode, max_terrains, unknown)
        self.n_labels = len(self.terrain_ids)
        self.terrain_names = terrain_names(table, self.terrain_ids, mode)
        self._slot_names: dict[int, str] = {}  # id -> the name of its first slot, as the
        for t, name in zip(self.terrain_ids, self.terrain_names, strict=True):  # single wrapper
            self._slot_names.setdefault(t, name)
        self.terrain_space = label_space(self.n_labels, bool(label_age))
        model = resolve_clock_model(base, clock_model, mode,
                                    getattr(getattr(base, "template", None), "action_mode",
                                            None))
        ids = {table.terrain_name(i): i for i in table.terrain_ids}
        first = not getattr(getattr(base, "template", None), "robot_variation", None)
        self.clock_labels = None if model is None else \
            [CombinedLabel(model, ids, unknown, table_first=first) for _ in range(n)]
        self.clocks = [LabelClock() for _ in range(n)]
        self.single_observation_space = spaces.Box(
            np.concatenate([inner.low, self.terrain_space.low]).astype(np.float32),
            np.concatenate([inner.high, self.terrain_space.high]).astype(np.float32),
            dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, n)
        self._empty = empty_label(self.terrain_space, self.n_labels)
        self._terrain = np.tile(self._empty, (n, 1))

    def _clear(self, rows: np.ndarray) -> None:
        for i in np.flatnonzero(rows):
            c = self.classifiers[i]
            if c.mode == "dynamic":
                if self.dynamic_memory:
                    c.finish()
                else:
                    c.table = MarkerTable(c.k)
                    c._matchers.clear()
            c.reset()
            if self.clock_labels is not None:
                self.clock_labels[i].reset()
            self.clocks[i].reset()
            self._terrain[i] = self._empty

    def _features(self, rows: list[int], traces) -> dict[int, StrideFeatures]:
        """The classifiers' per-stride numbers for the sub-envs ``rows``, computed together
        for the sub-envs of each gait (the same numbers, in far fewer numpy calls)."""
        if len(rows) < 2:  # one stride: nothing to batch
            return {}
        groups: dict[tuple, list[int]] = {}
        for i in rows:
            tr = traces[i]
            groups.setdefault((len(tr["hip_angle"]), gait_key(tr["gait"])), []).append(i)
        out: dict[int, StrideFeatures] = {}
        first = self.classifiers[0]
        for (_, key), members in groups.items():
            if len(members) < 2:
                continue
            entries = first.entry_markers(key) if self.mode == "static" else None
            feats = batch_features([traces[i] for i in members], first.k,
                                   first.detector.window, entries, key)
            out.update(zip(members, feats, strict=True))
        return out

    def _with_label(self, obs: np.ndarray) -> np.ndarray:
        return np.concatenate([np.asarray(obs, np.float32), self._terrain], axis=1)

    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None):
        mask = np.ones(self.num_envs, bool)
        if options and "reset_mask" in options:
            mask = np.asarray(options["reset_mask"], bool)
        if self._check_robot and options and "robot" in options:
            check_episode_robot(self.env.unwrapped, self.classifiers[0].table, options["robot"])
        obs, info = self.env.reset(seed=seed, options=options)
        self._clear(mask)
        return self._with_label(obs), info

    def step(self, actions):
        obs, rewards, terminated, truncated, info = self.env.step(actions)
        n = self.num_envs
        stride_mask = info.get("_stride")
        strode = np.zeros(n, bool) if stride_mask is None else np.asarray(stride_mask, bool)
        ended = None  # SAME_STEP: the sub-envs that ended, and were reset, in this step
        if self.env.metadata.get("autoreset_mode") == AutoresetMode.SAME_STEP:
            ended = np.asarray(info.get("_final_obs", np.zeros(n, bool)), bool)
            strode = strode | ended
        every = np.count_nonzero(strode) == n
        if ended is None and not every:
            self._clear(~strode)  # NEXT_STEP: these sub-envs were reset by this step
        traces = info.get("stride")
        rows = list(range(n)) if every else np.flatnonzero(strode).tolist()
        features = self._features(rows, traces)
        labs, sources = [], []
        for i in rows:
            lab = self.classifiers[i].update(traces[i], features.get(i))
            if self.clock_labels is not None:
                lab, source, _ = self.clock_labels[i].update(lab, traces[i])
                sources.append(source)
            self.clocks[i].update(lab)
            labs.append(lab)
        if labs:
            terrain = label_rows(labs, self.terrain_ids, self.terrain_space,
                                 [self.clocks[i] for i in rows])
            if every:
                self._terrain = terrain
            else:
                self._terrain[rows] = terrain
        info = dict(info)
        info["terrain_label"] = out = self._label_info(rows, labs, sources, every)
        info["_terrain_label"] = strode.copy()
        if ended is not None and ended.any():  # label the final observations, start afresh
            final = info["final_obs"].copy()
            for i in np.flatnonzero(ended):
                final[i] = np.concatenate([np.asarray(final[i], np.float32), self._terrain[i]])
            info["final_obs"] = final
            # the ended strides' label goes with their final info; their rows start afresh
            info["final_info"] = {**info.get("final_info", {}), "terrain_label": out,
                                  "_terrain_label": ended.copy()}
            info["_terrain_label"] = strode & ~ended
            self._clear(ended)
        return self._with_label(obs), rewards, terminated, truncated, info

    def _label_info(self, rows: list[int], labs: list, sources: list[str],
                    every: bool) -> dict[str, np.ndarray]:
        """``info["terrain_label"]``: each of ``LABEL_INFO`` (and ``name``, with a clock model
        ``source``) as an array over sub-envs, the answers ``labs`` in the rows ``rows``
        (``every``: all of them, in order) and the defaults elsewhere (0, -1, False, "")."""
        n = self.num_envs
        names = [self._slot_names.get(lab.held_label, "") for lab in labs]
        out: dict[str, np.ndarray] = {}
        for keys, get, dtype, blank in _LABEL_ARRAYS:  # one array per dtype, a row per key
            values = list(zip(*map(get, labs), strict=True))  # a tuple per key
            if every:
                block = np.array(values, dtype)
            else:
                block = np.full((len(keys), n), blank, dtype)
                if rows:
                    block[:, rows] = values
            out.update(zip(keys, block, strict=True))
        if self.clock_labels is not None:
            out["source"] = source = np.empty(n, object)
            if every:
                source[:] = sources
            else:
                source[:] = ""
                source[rows] = sources
        if not every:
            names, given = [""] * n, names
            for i, name in zip(rows, given, strict=True):
                names[i] = name
        out["name"] = np.asarray(names, dtype=str)  # a str array: comparable, NaN-free
        return out


def _fields(*keys: str):
    return keys, attrgetter(*keys)


# info["terrain_label"]'s arrays: (fields, their getter, dtype, value where a sub-env did not
# stride)
_LABEL_ARRAYS = ((*_fields("d", "margin", "estimate"), np.float64, 0.0),
                 (*_fields("held_label", "stride_label"), np.int64, -1),
                 (*_fields("steady", "unknown", "extrapolated"), bool, False))


def _copy_table(table: MarkerTable) -> MarkerTable:
    """A dynamic classifier grows its table: each sub-env gets its own copy."""
    import copy

    return copy.deepcopy(table)


def label_wrapper_for(env: gym.Env | VectorEnv, **kwargs: Any):
    """``TerrainLabelObservation`` for a single env, ``VectorTerrainLabelObservation`` for
    the native vector env."""
    if isinstance(env, VectorEnv):
        return VectorTerrainLabelObservation(env, **kwargs)
    from .observation import TerrainLabelObservation

    return TerrainLabelObservation(env, **kwargs)
