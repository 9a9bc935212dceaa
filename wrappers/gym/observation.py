"""``TerrainLabelObservation``: the dynamic-coupling terrain label in the observation."""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import RecordConstructorArgs

from ..core.classifier import UNKNOWN, TerrainClassifier
from ..core.clock_model import CombinedLabel, resolve_clock_model
from ..core.table import (
    DEFAULT_TABLE,
    SHIPPED_TABLES,
    MarkerTable,
    TableError,
    _differences,
    shipped_tables,
)

DEFAULT_MAX_TERRAINS = 8
LOG_D_RANGE = (-16.0, 3.0)

EXTRA_FIELDS = ("steady", "log10_d", "margin", "log10_stiffness_estimate")
AGE_FIELDS = ("label_age", "since_steady")  # [strides], with label_age=True
MAX_AGE = 64  # [strides]: the age fields stop counting here


class LabelClock:
    """How old the label is, per env: strides since the held label took its value (0 on the
    stride it changed; before any label, since the reset) and since the last steady stride
    (0: this one; ``MAX_AGE`` until the first), both counted up to ``MAX_AGE``."""

    def __init__(self):
        self.reset()

    def reset(self) -> None:
        self.held, self.age, self.since_steady = -1, 0, MAX_AGE

    def update(self, lab) -> None:
        if lab.held_label != self.held:
            self.held, self.age = lab.held_label, 0
        else:
            self.age = min(self.age + 1, MAX_AGE)
        self.since_steady = 0 if lab.steady else min(self.since_steady + 1, MAX_AGE)


def label_space(n_labels: int, age: bool = True) -> spaces.Box:
    """The terrain part appended to the observation: one-hot (n_labels), steady, log10_d,
    margin, log10_stiffness_estimate, and with ``age`` label_age and since_steady (see
    ``TerrainLabelObservation``)."""
    low = [0.0, LOG_D_RANGE[0], 0.0, 0.0] + ([0.0, 0.0] if age else [])
    high = [1.0, LOG_D_RANGE[1], 1.0, 9.0] + ([MAX_AGE, MAX_AGE] if age else [])
    low = np.concatenate([np.zeros(n_labels), low])
    high = np.concatenate([np.ones(n_labels), high])
    return spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)


def empty_label(space: spaces.Box, n_labels: int) -> np.ndarray:
    """The terrain part before the first stride: no label, log10_d at its top, no steady
    stride yet."""
    v = np.zeros(space.shape, np.float32)
    v[n_labels + 1] = LOG_D_RANGE[1]
    if space.shape[0] == n_labels + len(EXTRA_FIELDS) + len(AGE_FIELDS):
        v[n_labels + 5] = MAX_AGE
    return v


def label_vector(lab, terrain_ids: list[int], space: spaces.Box,
                 clock: LabelClock | None = None) -> np.ndarray:
    """The terrain part for the classifier's answer ``lab`` (a ``StrideLabel``), with the
    ages of ``clock`` (already updated with ``lab``) when the space has them: the row of
    ``label_rows``, in fewer calls (once per stride)."""
    n = len(terrain_ids)
    v = np.zeros(space.shape[0], np.float64)
    if lab.held_label in terrain_ids:
        v[terrain_ids.index(lab.held_label)] = 1.0  # the first slot of an id
    d, margin, est = lab.d, lab.margin, lab.estimate
    v[n] = float(lab.steady)
    v[n + 1] = math.log10(d) if 0 < d < math.inf else \
        (LOG_D_RANGE[0] if d == 0 else LOG_D_RANGE[1])
    v[n + 2] = margin if math.isfinite(margin) else 0.0
    v[n + 3] = math.log10(est) if math.isfinite(est) and est > 0 else 0.0
    if clock is not None and space.shape[0] > n + len(EXTRA_FIELDS):
        v[n + 4], v[n + 5] = clock.age, clock.since_steady
    np.maximum(v, space.low, out=v)  # np.clip: v holds no NaN
    return np.minimum(v, space.high, out=v).astype(np.float32)


def label_rows(labs: list, terrain_ids: list[int], space: spaces.Box,
               clocks: list[LabelClock] | None = None) -> np.ndarray:
    """``label_vector`` of each of ``labs`` (with ``clocks[i]``): (len(labs), L) float32."""
    n = len(terrain_ids)
    width = space.shape[0]
    ages = clocks is not None and width > n + len(EXTRA_FIELDS)
    slot = _first_slots(tuple(terrain_ids))
    rows = []
    for k, lab in enumerate(labs):
        row = [0.0] * width
        i = slot.get(lab.held_label)
        if i is not None:
            row[i] = 1.0
        d, margin, est = lab.d, lab.margin, lab.estimate
        row[n:n + 4] = (float(lab.steady),
                        math.log10(d) if 0 < d < math.inf else
                        (LOG_D_RANGE[0] if d == 0 else LOG_D_RANGE[1]),
                        margin if math.isfinite(margin) else 0.0,
                        math.log10(est) if math.isfinite(est) and est > 0 else 0.0)
        if ages:
            row[n + 4], row[n + 5] = clocks[k].age, clocks[k].since_steady
        rows.append(row)
    v = np.array(rows, np.float64).reshape(len(labs), width)
    np.maximum(v, space.low, out=v)  # np.clip: v holds no NaN
    return np.minimum(v, space.high, out=v).astype(np.float32)


@functools.lru_cache(maxsize=64)
def _first_slots(terrain_ids: tuple[int, ...]) -> dict[int, int]:
    """The first one-hot slot of each terrain id (as ``list.index``)."""
    slot: dict[int, int] = {}
    for i, t in enumerate(terrain_ids):
        slot.setdefault(t, i)
    return slot


def check_stride_trace(base) -> None:
    """The classifier reads ``info["stride"]``: refuse an env that does not give it."""
    if not getattr(base, "provides_stride_trace", False):
        raise TypeError(f"TerrainLabelObservation needs an env whose info['stride'] holds the "
                        f"stride's proprioceptive trace (BipedRHex-v2); "
                        f"{type(base).__name__} does not say it provides one (an env that "
                        "does sets the class attribute provides_stride_trace = True)")


def terrain_names(table: MarkerTable, terrain_ids: list[int], mode: str) -> list[str]:
    """The name of each one-hot slot: the table's ground names (static; "unknown" for the
    slot of ``classifier.UNKNOWN``), or "ground k" (dynamic: the k-th ground met in the
    walk)."""
    if mode == "dynamic":
        return [f"ground {k}" for k in terrain_ids]
    return ["unknown" if i == UNKNOWN else table.terrain_name(i) for i in terrain_ids]


def slot_ids(table: MarkerTable, mode: str, max_terrains: int, unknown: bool) -> list[int]:
    """The terrain id of each one-hot slot: the table's terrains (static) then, with
    ``unknown``, ``classifier.UNKNOWN``; or 0 .. max_terrains - 1 (dynamic)."""
    if mode == "dynamic":
        return list(range(max_terrains))
    return table.terrain_ids + ([UNKNOWN] if unknown else [])


def check_label_args(mode: str, max_terrains, unknown: bool = False) -> None:
    if mode not in ("static", "dynamic"):
        raise ValueError(f"TerrainLabelObservation: mode must be 'static' or 'dynamic', "
                         f"got {mode!r}")
    if not isinstance(unknown, bool):
        raise ValueError(f"TerrainLabelObservation: unknown must be a bool, got {unknown!r}")
    if unknown and mode == "dynamic":
        raise ValueError("TerrainLabelObservation: unknown=True is for static mode (dynamic "
                         "mode makes a new ground of a marker outside its table), got "
                         "mode='dynamic'")
    if isinstance(max_terrains, bool) or not isinstance(max_terrains, int) or \
            max_terrains < 1:
        raise ValueError(f"TerrainLabelObservation: max_terrains must be an int >= 1, "
                         f"got {max_terrains!r}")


def resolve_table(base, table, mode: str) -> MarkerTable:
    """The marker table: given, loaded from a path (checked against the env's robot and sim
    parameters, ``base``: the unwrapped env), the shipped default, or empty (dynamic)."""
    if isinstance(table, MarkerTable):
        return table
    if table is None and mode == "dynamic":
        return MarkerTable(100)
    if table is None:
        path = DEFAULT_TABLE
    elif isinstance(table, str) and table in shipped_tables():
        path = SHIPPED_TABLES / f"{table}.npz"
    else:
        path = Path(table)
        if not path.exists():
            raise FileNotFoundError(f"table: no marker table {str(table)!r}; shipped tables: "
                                    f"{shipped_tables()}, or the path of an .npz file made by "
                                    "`rhex-gym build-table`")
    expect = {}
    if hasattr(base, "robot") and hasattr(base, "sim_params"):
        expect = {"robot": dataclasses.asdict(base.robot),
                  "sim": dataclasses.asdict(base.sim_params)}
    return MarkerTable.load(path, expect=expect)


def check_episode_robot(base, table: MarkerTable, fixed: Any) -> None:
    """``reset(options={"robot": fixed})`` with a table checked at construction: the robot the
    options fix must be the table's too (as ``gym.make(..., robot=...)`` must), or
    ``TableError`` names the fields that differ. ``base``: the unwrapped env."""
    made_for = table.metadata.get("robot")
    if isinstance(fixed, (list, tuple)):  # the vector env: one mapping (or None) per sub-env
        for one in fixed:
            if one is not None:
                check_episode_robot(base, table, one)
        return
    if made_for is None or not hasattr(base, "robot") or not isinstance(fixed, Mapping):
        return  # no robot recorded, or options the env itself refuses, naming the field
    try:
        robot = dataclasses.asdict(dataclasses.replace(base.robot, **fixed))
    except (TypeError, ValueError):
        return  # a field RobotParams lacks or refuses: the env's reset names it
    if robot != made_for:
        raise TableError(f"reset(options={{'robot': ...}}): the marker table was made for "
                         f"another robot: {_differences(made_for, robot)}; calibrate a table "
                         "for this one (rhex-gym calibrate --robot ...), or pass a MarkerTable "
                         "to use it as it is")


# info["terrain_label"]: these fields of classifier.StrideLabel, under their names (and "name")
LABEL_INFO = ("held_label", "steady", "d", "margin", "estimate", "stride_label", "unknown",
              "extrapolated")


class TerrainLabelObservation(gym.ObservationWrapper, RecordConstructorArgs):
    """Appends the terrain label of the dynamic-coupling classifier to the observation.

    After every step the wrapper classifies the stride from ``info["stride"]`` (the
    proprioceptive trace: hip angles and speeds, their clock references, the gait) and appends:

    - the label as a one-hot over the table's terrains (static mode) or over ``max_terrains``
      slots (dynamic mode); all zeros until the first steady stride. The label held is the one
      of the last steady stride (what the robot believes during a transient);
    - ``steady``: 1 if this stride was steady (Poincare distance inside the ball), else 0;
    - ``log10_d``: log10 of the Poincare distance (Eq. 3), clipped to [-16, 3];
    - ``margin``: how clearly the best entry beat the second, in [0, 1];
    - ``log10_stiffness_estimate``: log10 of the stiffness estimate [N/m], 0 if unknown;
    - with ``label_age=True`` (default), how old the label is (``LabelClock``): ``label_age``,
      the strides since the held label took its value (0 on the stride it changed), and
      ``since_steady``, the strides since the last steady stride (0: this one), both [strides]
      up to 64. A label changes a stride or more after the ground does (the classifier waits
      for steady state), so a policy reading it needs to know how fresh it is.

    It reads nothing else: not the true terrain, not the simulator. ``info["terrain_label"]``
    is the classifier's answer for the stride (``classifier.StrideLabel``'s names):

    - ``held_label``: the terrain id held, the label of the last steady stride (-1 before the
      first); the one-hot shows it;
    - ``stride_label``: this stride's own label, the terrain id of its best entry (-1: none,
      e.g. a stride on no clock's cycle);
    - ``name``: the held label's ground name ("" before the first label: the first steady
      stride, or with a clock model the first stride; "unknown" with ``unknown=True``);
    - ``steady`` (Eq. 3 inside the ball), ``d`` (Eq. 3), ``margin`` (in [0, 1]),
      ``estimate`` (stiffness [N/m], nan if unknown);
    - ``unknown``: the stride was steady and its marker lay outside the table
      (``unknown=True`` only);
    - ``extrapolated``: the stiffness estimate is clipped at the end of its entries.

    ``terrain_names`` names the one-hot slots. State is cleared on reset. In dynamic
    mode each episode starts with an empty table (paper Section V: slot k is the k-th ground
    met in this walk), unless ``dynamic_memory=True`` keeps what was learned across episodes
    (then slot meanings differ between the envs of a vector env).

    Args:
        env: an env whose ``info["stride"]`` has the channels of BipedRHex-v2 and whose
            observation space is a ``Box``.
        table: a ``MarkerTable``, a path, the name of a shipped table ("grounds", "table1";
            ``shipped_tables()``), or None for the shipped table of all grounds (static mode)
            or an empty table (dynamic mode).
        mode: ``"static"`` (paper Section IV) or ``"dynamic"`` (Section V).
        matcher: ``"template"`` (Eq. 9) or ``"learned"`` (LDA on the same markers).
        flatten: True: a flat ``Box`` (observation, then the terrain part); False: a
            ``Dict`` with keys ``"observation"`` and ``"terrain"``.
        max_terrains: one-hot size in dynamic mode.
        dynamic_memory: keep the dynamic table across episodes.
        label_age: append ``label_age`` and ``since_steady`` (False: the four fields only).
        unknown: static mode only. True: one more one-hot slot, named "unknown", after the
            table's terrains; it is set when the last steady stride's marker lay outside the
            table (``TerrainClassifier(unknown=True)``, ``wrappers.core.coverage``), and then
            ``info["terrain_label"]["name"]`` is "unknown". False (default): the layout and
            labels of earlier versions, for policies trained on them.
        simulate_clocks: static mode. A clock the table lacks (a continuous action, or a
            library gait a table was not built for) gets its entries simulated by the env on
            the table's grounds at its first steady stride that follows a stride of the same
            clock (``rhex_gym.bridge.clock_entries``, about 0.02 s per ground, once per clock and
            wrapper), so that every steady stride of a clock held for two strides is
            labelled.
            None (default): when the env's robot can be simulated
            (``clock_entries.marker_simulation``); True: required; False: never (such
            strides get no label from the table, with a warning; the clock model, when on,
            still labels them). The new entries join the
            table (a ``MarkerTable`` passed in grows); ``clock_entries`` counts the work.
        clock_model: static mode. A label on every stride for any clock sequence
            (``wrappers.core.clock_model``, ``docs/continuous_label.md``): where today's path
            is silent (a stride not steady, or of a clock without entries: a stochastic
            policy's), the label is the clock model's (a per-stride net over the stride's
            marker, torques and clocks, filtered over strides); a steady stride matched by
            the table keeps the table's label, unless the env draws its robot per episode
            (``robot_variation``: then the clock model answers every stride). None
            (default): the shipped model (``wrappers/tables/clock_model.npz``) on a
            continuous-action env whose robots lie in its trained range (else none, with a
            warning), none on a discrete one; True: the shipped one, required; False: none
            (the labels of earlier versions); or a path / ``ClockModel``. A model that does
            not fit the env (action mode, simulation, robot range) raises ``TableError``
            naming the field; a clock outside its box raises ``ClockOutsideBox``.
            With a clock model, ``info["terrain_label"]`` has two more keys: ``source``,
            whose label is shown ("table", "clock_model", or "held": the label held before),
            and ``clock_model``, the clock model's own answer (``name``, ``p``: its
            filtered posterior, ``unknown``, ``stride_name``: the net alone on this stride).

    Example:
        >>> import gymnasium as gym
        >>> import rhex_gym
        >>> from wrappers import TerrainLabelObservation
        >>> env = TerrainLabelObservation(gym.make("rhex_gym:BipedRHex-v2"))
        >>> obs, info = env.reset(seed=0)
        >>> env.observation_space.shape[0] - env.env.observation_space.shape[0]  # 8 + 4 + 2
        14
        >>> for _ in range(6):
        ...     obs, *_ , info = env.step(1)  # gait 1: "default"
        >>> info["terrain_label"]["steady"], round(info["terrain_label"]["estimate"])
        (True, 30000)
        >>> obs[-14:-6]  # one-hot over k30000 ... k5000, sand, mud, ice
        array([1., 0., 0., 0., 0., 0., 0., 0.], dtype=float32)
        >>> obs[-2:]  # label_age, since_steady [strides]
        array([2., 0.], dtype=float32)
    """

    def __init__(self, env: gym.Env, table: MarkerTable | str | Path | None = None,
                 mode: str = "static", matcher: str = "template", flatten: bool = True,
                 max_terrains: int = DEFAULT_MAX_TERRAINS, dynamic_memory: bool = False,
                 label_age: bool = True, unknown: bool = False,
                 simulate_clocks: bool | None = None, clock_model=None):
        RecordConstructorArgs.__init__(self, table=table, mode=mode, matcher=matcher,
                                       flatten=flatten, max_terrains=max_terrains,
                                       dynamic_memory=dynamic_memory, label_age=label_age,
                                       unknown=unknown, simulate_clocks=simulate_clocks,
                                       clock_model=clock_model)
        self.clock = LabelClock()
        self.dynamic_memory = bool(dynamic_memory)
        gym.ObservationWrapper.__init__(self, env)
        if not isinstance(env.observation_space, spaces.Box) or \
                len(env.observation_space.shape) != 1:
            raise TypeError("TerrainLabelObservation needs a flat Box observation space, got "
                            f"{env.observation_space}")
        check_label_args(mode, max_terrains, unknown)
        check_stride_trace(env.unwrapped)
        # a table loaded by name or path is checked against the env's robot, here and at
        # every reset that fixes the robot (reset(options={"robot": ...})); one passed in is
        # used as it is
        self._check_robot = not isinstance(table, MarkerTable) and mode == "static"
        table = resolve_table(env.unwrapped, table, mode)
        from rhex_gym.bridge.clock_entries import clock_entries_for  # simulates clocks

        self.clock_entries = clock_entries_for(env.unwrapped, table, simulate_clocks) \
            if mode == "static" else None
        self.classifier = TerrainClassifier(
            table, mode=mode, matcher=matcher,
            max_terrains=max_terrains if mode == "dynamic" else None, unknown=unknown,
            complete_gait=self.clock_entries)
        self.terrain_ids = slot_ids(table, mode, max_terrains, unknown)
        self.n_labels = len(self.terrain_ids)
        self.terrain_names = terrain_names(table, self.terrain_ids, mode)
        model = resolve_clock_model(env.unwrapped, clock_model, mode)
        self.clock_label = None if model is None else CombinedLabel(
            model, {table.terrain_name(i): i for i in table.terrain_ids}, unknown,
            table_first=not getattr(env.unwrapped, "robot_variation", None))
        self.flatten = flatten
        self.terrain_space = label_space(self.n_labels, bool(label_age))
        inner = env.observation_space
        if flatten:
            self.observation_space = spaces.Box(
                np.concatenate([inner.low, self.terrain_space.low]).astype(np.float32),
                np.concatenate([inner.high, self.terrain_space.high]).astype(np.float32),
                dtype=np.float32)
        else:
            self.observation_space = spaces.Dict({"observation": inner,
                                                  "terrain": self.terrain_space})
        self._terrain = empty_label(self.terrain_space, self.n_labels)

    def _terrain_vector(self, lab) -> np.ndarray:
        self.clock.update(lab)
        return label_vector(lab, self.terrain_ids, self.terrain_space, self.clock)

    def observation(self, observation: np.ndarray):
        if self.flatten:
            return np.concatenate([np.asarray(observation, np.float32), self._terrain])
        return {"observation": observation, "terrain": self._terrain.copy()}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if self._check_robot and options and "robot" in options:  # before any state is lost
            check_episode_robot(self.env.unwrapped, self.classifier.table, options["robot"])
        if self.classifier.mode == "dynamic":
            if self.dynamic_memory:
                self.classifier.finish()  # keep the ground collected at the end of the episode
            else:
                self.classifier.table = MarkerTable(self.classifier.k)
                self.classifier._matchers.clear()
        self.classifier.reset()
        if self.clock_label is not None:
            self.clock_label.reset()
        self.clock.reset()
        self._terrain = empty_label(self.terrain_space, self.n_labels)
        self.env.unwrapped.render_label = ""  # the renderer's overlay shows the label
        obs, info = self.env.reset(seed=seed, options=options)
        return self.observation(obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        lab = self.classifier.update(info["stride"])
        cl = None
        if self.clock_label is not None:
            lab, source, cl = self.clock_label.update(lab, info["stride"])
        self._terrain = self._terrain_vector(lab)
        info = dict(info)
        held = self.terrain_ids.index(lab.held_label) if lab.held_label in self.terrain_ids \
            else None
        self.env.unwrapped.render_label = "" if held is None else self.terrain_names[held]
        info["terrain_label"] = {k: getattr(lab, k) for k in LABEL_INFO}
        info["terrain_label"]["name"] = "" if held is None else self.terrain_names[held]
        if cl is not None:  # with a clock model only: the keys of earlier versions otherwise
            info["terrain_label"]["source"] = source
            info["terrain_label"]["clock_model"] = {
                "name": cl.name, "p": cl.p, "unknown": cl.unknown,
                "stride_name": self.clock_label.labeler.names[cl.stride_label]}
        return self.observation(obs), reward, terminated, truncated, info
