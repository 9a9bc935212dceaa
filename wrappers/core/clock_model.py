"""A terrain label on every stride for any clock sequence (issue 34): the clock model.

Today's path (``classifier.TerrainClassifier``) labels a stride only when it is steady (Eq. 3)
and matches it against the table's entries of its clock, so a stochastic policy, which draws
a new clock every stride, never reaches a limit cycle and gets no label. The clock model
labels every stride:

1. **Features** (``binned_channels``, ``feature_vector``): the stride's marker of Eq. 8
   (hip-angle error and hip-speed error of both legs) and the motor torques, resampled to
   ``k`` phase bins (``markers.resample_bins``, then pooled by ``pool``), with this
   stride's clock and the previous stride's clock in action units (the continuous action
   box, ``action_box``).
   Torque is the motor driver's command, which the sensor model leaves as it is.
2. **Per-stride classifier** (``ClockModel.log_proba``): a small MLP (ReLU), trained with
   torch on simulated strides of Gaussian policies over random tracks of the model's grounds,
   with and without the sensor model and across ``robot_variation``
   (``rhex_gym.bridge.clock_model_data``, ``clock_model_train``); inference here in numpy.
3. **Filter over strides** (``GroundFilter``): a hidden Markov model over the grounds with a
   switching probability per stride (grounds persist for metres): the forward recursion of
   the per-stride likelihoods (the net's posteriors over its uniform class prior), tempered
   by ``beta`` (neighbouring strides' errors are correlated, so each counts for less than
   an independent observation) and floored (one confident wrong stride cannot lock it).
4. **Unknown**: a stride whose filtered top posterior stays below ``unknown_threshold`` is
   "unknown" (``ClockLabel.unknown``). It does not flag a ground beyond the model's range
   under a stochastic policy (the net names the nearest ground); a held clock keeps the
   table's test (``CombinedLabel``). ``docs/continuous_label.md`` has the figures.

``ClockLabeler`` keeps one walk's state (previous clock, filter) and gives a ``ClockLabel``
per stride. The model file (``.npz``) holds the weights, the feature scaling and a JSON
metadata record (format version, the robot, sensor models, grounds, action box and env id it
was trained for, the versions of torch and numpy, its validation figures); ``load_clock_model``
checks all of it and raises ``TableError`` naming the field; ``check_robot_fits`` checks an
env's robots against the trained range. ``CombinedLabel`` joins the clock model to today's
label in the wrappers. ``ClockModel.stride_log_proba`` is the wrappers' fast path (float32,
the scaling folded in, pooled bins in one weighted sum), pinned against ``features`` and
``log_proba`` by the tests. Nothing here imports torch, pymunk or rhex_gym.
"""

from __future__ import annotations

import functools
import json
import math
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .classifier import UNKNOWN
from .markers import resample_bins, stride_errors
from .table import TableError, _differences

FORMAT_VERSION = 1
KIND = "clock_model"
SHIPPED_CLOCK_MODEL = Path(__file__).resolve().parents[1] / "tables" / "clock_model.npz"
BOX_TOL = 1e-6  # [action units]: a clock this far outside the box is still in it
CHANNELS = ("hip_angle_error_1", "hip_angle_error_2", "hip_speed_error_1",
            "hip_speed_error_2", "torque_1", "torque_2")


class ClockOutsideBox(ValueError):  # noqa: N818 - named for what it says
    """A stride's clock lies outside the action box the clock model was trained on."""


def clock_action(gait: Sequence[float], box: Sequence[Sequence[float]]) -> np.ndarray:
    """The clock (t_c, duty, phi_s, phi_0) in action units of ``box`` ((lo, hi) per field):
    lo -> -1, hi -> +1. Raises ``ClockOutsideBox`` naming the field beyond the box."""
    g = np.asarray(gait, np.float64).ravel()
    lo = np.array([b[0] for b in box], np.float64)
    hi = np.array([b[1] for b in box], np.float64)
    if g.shape != lo.shape:
        raise ValueError(f"clock_action: a clock has {len(lo)} fields, got {g!r}")
    a = 2.0 * (g - lo) / (hi - lo) - 1.0
    bad = np.flatnonzero(~(np.abs(a) <= 1.0 + BOX_TOL))
    if len(bad):
        i = int(bad[0])
        raise ClockOutsideBox(f"clock {tuple(float(x) for x in g)}: field {i} = {g[i]:.6g} lies "
                              f"outside the clock model's action box [{lo[i]:g}, {hi[i]:g}]; "
                              "the model labels clocks of the continuous action box only")
    return np.clip(a, -1.0, 1.0)


def binned_channels(stride: Mapping[str, np.ndarray], k: int) -> np.ndarray:
    """(k, 6): the stride's hip-angle and hip-speed errors (``markers.stride_errors``) and
    torques, as means over k equal phase bins (``markers.resample_bins``)."""
    x = np.empty((len(stride["hip_angle"]), 6))
    x[:, :4] = stride_errors(stride)
    x[:, 4:] = stride["torque"]
    return resample_bins(x, k)


@functools.lru_cache(maxsize=4096)
def _pooled_bins(n: int, k: int, pool: int) -> tuple[np.ndarray, np.ndarray]:
    """(first sample of each pooled bin, (n,) weight of each sample): the mean over ``pool``
    consecutive bins of k equal bins of n samples (``markers.resample_bins``, ``pool_bins``)
    as one weighted sum per pooled bin. A stochastic policy's strides have many lengths, so
    the cache is large (about 6 KB each)."""
    edges = (np.arange(k) * n) // k
    per_bin = np.diff(np.append(edges, n)).astype(np.float64)
    weight = np.repeat(1.0 / (pool * per_bin), per_bin.astype(np.int64))
    first = np.ascontiguousarray(edges[::pool])
    first.flags.writeable = weight.flags.writeable = False
    return first, weight


def pooled_channel_rows(stride: Mapping[str, np.ndarray], k: int, pool: int = 1
                        ) -> np.ndarray:
    """``pool_bins(binned_channels(stride, k), pool).T``, (6, k // pool) channel-major, in a
    few numpy calls over contiguous rows (the wrappers' path; equal to rounding)."""
    n = len(stride["hip_angle"])
    if n < k:
        return pool_bins(binned_channels(stride, k), pool).T
    x = np.empty((6, n))
    np.subtract(stride["hip_angle"].T, stride["ref_angle"].T, out=x[0:2])
    np.subtract(stride["hip_speed"].T, stride["ref_speed"].T, out=x[2:4])
    x[4:6] = stride["torque"].T
    first, weight = _pooled_bins(n, k, pool)
    x *= weight
    return np.add.reduceat(x, first, axis=1)


def pool_bins(binned: np.ndarray, pool: int) -> np.ndarray:
    """Means over ``pool`` consecutive bins of (..., k, c): (..., k // pool, c)."""
    if pool == 1:
        return binned
    *lead, k, c = binned.shape
    return binned.reshape(*lead, k // pool, pool, c).mean(axis=-2)


def feature_vector(binned: np.ndarray, clock: np.ndarray, prev_clock: np.ndarray,
                   pool: int = 1) -> np.ndarray:
    """The net's input of strides (..., k, 6) with clocks (..., 4) in action units:
    (..., 6 k / pool + 8): the pooled bins (channel-major), the clock, the previous clock."""
    b = pool_bins(np.asarray(binned, np.float64), pool)
    flat = np.swapaxes(b, -1, -2).reshape(*b.shape[:-2], -1)
    return np.concatenate([flat, clock, prev_clock], axis=-1)


def _log_softmax(z: np.ndarray) -> np.ndarray:
    z = z - z.max(axis=-1, keepdims=True)
    return z - np.log(np.exp(z).sum(axis=-1, keepdims=True))


@dataclass
class ClockLabel:
    """The clock model's answer for one stride."""

    label: int  # index into ``ClockModel.grounds`` of the filtered top ground; -1: unknown
    name: str  # that ground's name, "unknown"
    p: float  # the filtered posterior of the top ground
    margin: float  # top posterior minus the second
    stride_label: int  # this stride's own top ground (the net alone)
    unknown: bool


class ClockModel:
    """The per-stride classifier (weights and feature scaling) and its filter settings.

    ``weights``: [(W, b), ...] of the MLP, W of shape (in, out) (ReLU between layers);
    ``mean``, ``std``: the feature scaling; ``metadata``: the JSON record (``k``, ``pool``,
    ``grounds``: names in output order, ``action_box``, filter settings ``switch``,
    ``beta``, ``floor``, ``unknown_threshold``, and what it was built for).
    """

    def __init__(self, weights: list[tuple[np.ndarray, np.ndarray]], mean: np.ndarray,
                 std: np.ndarray, metadata: dict[str, Any]):
        self.weights = [(np.asarray(w, np.float64), np.asarray(b, np.float64))
                        for w, b in weights]
        self.mean, self.std = np.asarray(mean, np.float64), np.asarray(std, np.float64)
        self.metadata = dict(metadata)
        self.k = int(self.metadata["k"])
        self.pool = int(self.metadata.get("pool", 1))
        self.grounds = list(self.metadata["grounds"])
        self.box = [tuple(map(float, b)) for b in self.metadata["action_box"]]
        self._check_shapes("ClockModel")
        self._prepare()

    def _prepare(self) -> None:
        """The run-time form: the feature scaling folded into the first layer, float32."""
        w0, b0 = self.weights[0]
        w_fold = w0 / self.std[:, None]
        b_fold = b0 - (self.mean / self.std) @ w0
        self._fast = [(w_fold.astype(np.float32), b_fold.astype(np.float32))] + \
            [(w.astype(np.float32), b.astype(np.float32)) for w, b in self.weights[1:]]
        self._box_lo = [b[0] for b in self.box]
        self._box_scale = [2.0 / (b[1] - b[0]) for b in self.box]
        self._x = np.empty(self.n_features, np.float32)

    def _check_shapes(self, where: str) -> None:
        n_in = 6 * (self.k // self.pool) + 8
        dims = [n_in] + [b.shape[0] for _, b in self.weights]
        ok = (self.k % self.pool == 0 and self.mean.shape == (n_in,)
              and self.std.shape == (n_in,) and np.all(self.std > 0)
              and len(self.weights) >= 1 and dims[-1] == len(self.grounds)
              and all(w.shape == (dims[i], dims[i + 1]) and b.shape == (dims[i + 1],)
                      for i, (w, b) in enumerate(self.weights)))
        finite = all(np.all(np.isfinite(w)) and np.all(np.isfinite(b)) for w, b in self.weights)
        if not ok or not finite or not np.all(np.isfinite(self.mean)):
            raise TableError(f"{where}: weights: shapes {[w.shape for w, _ in self.weights]}, "
                             f"feature scaling {self.mean.shape}, {len(self.grounds)} grounds "
                             f"and k={self.k}, pool={self.pool} do not fit together (or are not "
                             "finite)")

    @property
    def n_features(self) -> int:
        return self.mean.shape[0]

    def log_proba(self, x: np.ndarray) -> np.ndarray:
        """Log posteriors over ``grounds`` of features x (..., n_features)."""
        h = (np.asarray(x, np.float64) - self.mean) / self.std
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(self.weights):
            h = h @ w + b
            if i < last:
                np.maximum(h, 0.0, out=h)
        return _log_softmax(h)

    def log_proba_one(self, x: np.ndarray) -> list[float]:
        """``log_proba`` of one stride's features (n_features,), as a list: float32 and with
        the scaling folded into the first layer (the wrappers' path; equal to float32
        rounding)."""
        h = x
        last = len(self._fast) - 1
        for i, (w, b) in enumerate(self._fast):
            h = h @ w
            h += b
            if i < last:
                np.maximum(h, 0.0, out=h)
        z = h.tolist()
        top = max(z)
        lse = top + math.log(sum(math.exp(v - top) for v in z))
        return [v - lse for v in z]

    def stride_log_proba(self, stride: Mapping[str, np.ndarray], prev_clock: list | None
                         ) -> tuple[list[float], list[float]]:
        """(log posteriors, this stride's clock in action units) of one stride, as lists:
        ``features`` then ``log_proba`` in the wrappers' fast form. ``ClockOutsideBox`` for
        a clock outside the box."""
        g = stride["gait"]
        clock = [(float(v) - lo) * sc - 1.0
                 for v, lo, sc in zip(g, self._box_lo, self._box_scale, strict=True)]
        if not all(abs(c) <= 1.0 + BOX_TOL for c in clock):
            clock_action(g, self.box)  # raises ClockOutsideBox naming the field
        clock = [min(1.0, max(-1.0, c)) for c in clock]
        b = pooled_channel_rows(stride, self.k, self.pool)
        x, nb = self._x, b.size
        x[:nb] = b.ravel()
        x[nb:nb + 4] = clock
        x[nb + 4:] = clock if prev_clock is None else prev_clock
        return self.log_proba_one(x), clock

    def features(self, stride: Mapping[str, np.ndarray], prev_clock: np.ndarray | None
                 ) -> tuple[np.ndarray, np.ndarray]:
        """(features, this stride's clock in action units) of one stride; ``prev_clock`` the
        previous stride's (None: the walk's first stride, which takes its own)."""
        clock = clock_action(stride["gait"], self.box)
        prev = clock if prev_clock is None else prev_clock
        return feature_vector(binned_channels(stride, self.k), clock, prev, self.pool), clock

    # -- files ------------------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        """One ``.npz``: the weights, the scaling and the metadata; written atomically."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = dict(self.metadata, format_version=FORMAT_VERSION, kind=KIND)
        arrays = {"metadata": np.array(json.dumps(meta, sort_keys=True)),
                  "mean": self.mean.astype(np.float32), "std": self.std.astype(np.float32)}
        for i, (w, b) in enumerate(self.weights):
            arrays[f"w{i}"], arrays[f"b{i}"] = w.astype(np.float32), b.astype(np.float32)
        tmp = path.with_name(f".{path.name}.tmp.npz")
        np.savez_compressed(tmp, **arrays)
        tmp.replace(path)


REQUIRED_META = ("k", "pool", "grounds", "action_box", "action_mode", "switch", "beta",
                 "floor", "unknown_threshold")


def load_clock_model(path: str | Path, expect: Mapping[str, Any] | None = None) -> ClockModel:
    """Load a clock model (``ClockModel.save``, ``rhex-gym build-clock-model``). ``expect``:
    metadata keys and the values they must have (e.g. the env's robot, sim parameters and
    action mode); a file that is no clock model, is corrupt, or was made for something else
    raises ``TableError`` naming the field."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
        if "metadata" not in data:
            raise TableError(f"clock model {path}: not a clock model (no 'metadata' array; it "
                             f"holds {sorted(data)})")
        meta = json.loads(str(data["metadata"]))
    except (FileNotFoundError, TableError):
        raise
    except ValueError as e:
        if not zipfile.is_zipfile(path):
            raise TableError(f"clock model {path}: not an .npz file (a clock model is the zip "
                             "archive that ClockModel.save and rhex-gym build-clock-model "
                             "write)") from None
        raise TableError(f"clock model {path}: cannot be read ({type(e).__name__}: {e})") \
            from None
    except Exception as e:  # noqa: BLE001 - any decoding failure is a corrupt file
        raise TableError(f"clock model {path}: cannot be read ({type(e).__name__}: {e})") \
            from None
    if not isinstance(meta, dict):
        raise TableError(f"clock model {path}: metadata must be a JSON object")
    if meta.get("kind") != KIND:
        raise TableError(f"clock model {path}: kind {meta.get('kind')!r}, not {KIND!r} (a "
                         "marker table? load it with MarkerTable.load)")
    if meta.get("format_version") != FORMAT_VERSION:
        raise TableError(f"clock model {path}: format_version {meta.get('format_version')!r}, "
                         f"this code reads {FORMAT_VERSION}")
    missing = [k for k in REQUIRED_META if k not in meta]
    if missing:
        raise TableError(f"clock model {path}: metadata lacks {missing}")
    n_layers = sum(1 for k in data if k.startswith("w"))
    names = ["mean", "std"] + [f"{p}{i}" for i in range(n_layers) for p in "wb"]
    absent = [k for k in names if k not in data]
    if n_layers == 0 or absent:
        raise TableError(f"clock model {path}: missing arrays {absent or ['w0', 'b0']}")
    wrong = [k for k in names if data[k].dtype.kind != "f"]
    if wrong:
        raise TableError(f"clock model {path}: arrays {wrong} are not floats")
    for key, want in (expect or {}).items():
        have = meta.get(key)
        if have != want:
            raise TableError(f"clock model {path} was made for another {key}: "
                             f"{_differences(have, want).replace('table', 'model')}; build "
                             f"one for this env (rhex-gym build-clock-model) or pass "
                             "clock_model=False")
    weights = [(data[f"w{i}"], data[f"b{i}"]) for i in range(n_layers)]
    try:
        return ClockModel(weights, data["mean"], data["std"], meta)
    except TableError as e:
        raise TableError(f"clock model {path}: {e}") from None
    except (KeyError, TypeError, ValueError) as e:
        raise TableError(f"clock model {path}: metadata field {e} is malformed") from None


class GroundFilter:
    """HMM forward filter over G grounds: each stride the belief moves to another ground with
    probability ``switch`` (spread uniformly), then is multiplied by the stride's likelihood
    (its log posterior over a uniform prior, times ``beta``, floored at log ``floor``).

    ``update(log_p)`` -> the filtered posterior (G,). ``reset()`` forgets the walk.
    """

    def __init__(self, n: int, switch: float, beta: float = 1.0, floor: float = 1e-4):
        if not (n >= 1 and 0.0 <= switch < 1.0 and beta > 0 and 0.0 < floor < 1.0):
            raise ValueError(f"GroundFilter: need n >= 1, 0 <= switch < 1, beta > 0 and "
                             f"0 < floor < 1, got n={n}, switch={switch}, beta={beta}, "
                             f"floor={floor}")
        self.n, self.switch, self.beta = int(n), float(switch), float(beta)
        self.log_floor = math.log(floor)
        self.reset()

    def reset(self) -> None:
        self._post = [1.0 / self.n] * self.n

    def update(self, log_p) -> np.ndarray:
        """The filtered posterior (G,) after a stride of log posteriors ``log_p`` (G,)."""
        return np.array(self.update_list([float(v) for v in np.ravel(log_p)]))

    def update_list(self, log_p: list[float]) -> list[float]:
        """``update`` on plain floats (G is small: a list is faster than numpy here)."""
        post, s, n = self._post, self.switch, self.n
        if n > 1:  # (1 - s) post + s (1 - post) / (n - 1)
            c = s / (n - 1)
            a = 1.0 - s - c
            prior = [p * a + c for p in post]
        else:
            prior = post
        beta, lf = self.beta, self.log_floor
        w = [math.log(max(p, 1e-300)) + beta * (v if v > lf else lf)
             for p, v in zip(prior, log_p, strict=True)]
        top = max(w)
        e = [math.exp(v - top) for v in w]
        total = sum(e)
        self._post = [v / total for v in e]
        return self._post

    @property
    def post(self) -> np.ndarray:
        return np.array(self._post)


def filter_sequence(log_p: np.ndarray, switch: float, beta: float, floor: float) -> np.ndarray:
    """``GroundFilter`` over a walk's per-stride log posteriors (T, G): (T, G) posteriors."""
    f = GroundFilter(log_p.shape[1], switch, beta, floor)
    return np.array([f.update(row) for row in log_p])


class ClockLabeler:
    """One walk's clock-model labels: ``update(stride)`` -> ``ClockLabel``; ``reset()``.
    ``grounds``: the names the answer may take (a table's slots; None: all of the model's),
    the net's posterior renormalised over them."""

    def __init__(self, model: ClockModel, grounds: Sequence[str] | None = None):
        self.model = model
        m = model.metadata
        names = model.grounds if grounds is None else [g for g in model.grounds if g in grounds]
        if not names:
            raise TableError(f"clock model: none of its grounds {model.grounds} is among "
                             f"{list(grounds or [])}")
        self.names = names
        self.index = np.array([model.grounds.index(g) for g in names])
        self.filter = GroundFilter(len(names), float(m["switch"]), float(m["beta"]),
                                   float(m["floor"]))
        self.unknown_threshold = float(m["unknown_threshold"])
        self.reset()

    def reset(self) -> None:
        self.filter.reset()
        self.prev_clock: list[float] | None = None

    def update(self, stride: Mapping[str, np.ndarray]) -> ClockLabel:
        log_p, clock = self.model.stride_log_proba(stride, self.prev_clock)
        self.prev_clock = clock
        if len(self.index) < len(self.model.grounds):
            log_p = _log_softmax(np.array(log_p)[self.index]).tolist()
        values = self.filter.update_list(log_p)
        top = max(range(len(values)), key=values.__getitem__)
        p = values[top]
        margin = p - (max(v for i, v in enumerate(values) if i != top)
                      if len(values) > 1 else 0.0)
        unknown = p < self.unknown_threshold
        return ClockLabel(-1 if unknown else top, "unknown" if unknown else self.names[top],
                          p, margin, max(range(len(log_p)), key=log_p.__getitem__), unknown)


def resolve_clock_model(base, spec, mode: str, action_mode: str | None = None
                        ) -> ClockModel | None:
    """The wrappers' ``clock_model`` argument for env ``base`` (unwrapped): None (default): the
    shipped model when ``base`` is a continuous-action env in static mode and the model was
    made for its robot and simulation parameters (else none, with a warning for another
    robot); False: none; True: the shipped one, required; a path or a ``ClockModel``: that
    one. A model used is checked against the env (``TableError`` naming the field).
    ``action_mode``: the env's (default: ``base.action_mode``)."""
    if spec is False:
        return None
    if spec is not None and not isinstance(spec, (bool, str, Path, ClockModel)):
        raise ValueError(f"clock_model must be None, True, False, a path or a ClockModel, got "
                         f"{spec!r}")
    if action_mode is None:
        action_mode = getattr(base, "action_mode", None)
    if spec is None and (mode != "static" or action_mode != "continuous"
                         or not SHIPPED_CLOCK_MODEL.exists()):
        return None
    if mode != "static":
        raise ValueError("clock_model is for static mode (its labels are the table's grounds); "
                         f"got mode={mode!r}")
    import dataclasses

    expect: dict[str, Any] = {"action_mode": action_mode}
    ranges = _env_setting(base, "clock_ranges")
    if ranges is not None and action_mode == "continuous":  # the env's clock box
        expect["action_box"] = [[float(lo), float(hi)] for _, lo, hi, _ in ranges]
    robot = variation = None
    if hasattr(base, "robot") and hasattr(base, "sim_params"):
        expect["sim"] = dataclasses.asdict(base.sim_params)
        robot = dataclasses.asdict(base.robot)
        variation = _env_setting(base, "robot_variation") or {}
    path = SHIPPED_CLOCK_MODEL if spec in (None, True) else Path(spec)
    try:
        if isinstance(spec, ClockModel):
            for key, want in expect.items():
                if spec.metadata.get(key) != want:
                    raise TableError(f"clock model was made for another {key}: "
                                     f"{_differences(spec.metadata.get(key), want)}")
            model = spec
        else:
            model = load_clock_model(path, expect)
        if robot is not None:
            check_robot_fits(model.metadata, robot, variation)
    except TableError as e:
        if spec is not None:
            raise
        import warnings

        warnings.warn(f"TerrainLabelObservation: the shipped clock model does not fit this "
                      f"env, so strides off a limit cycle get no label ({e})",
                      RuntimeWarning, stacklevel=3)
        return None
    return model


def _env_setting(base, name: str):
    """The env's attribute ``name``, or its template's (a vector env), or None."""
    return getattr(base, name, None) or getattr(getattr(base, "template", None), name, None)


def check_robot_fits(meta: Mapping[str, Any], robot: Mapping[str, float],
                     variation: Mapping[str, Sequence[float]] | None = None) -> None:
    """Raise ``TableError`` naming the field unless every robot the env can draw lies inside
    the robots the model was trained on: the env's ``robot`` (``RobotParams`` as a dict),
    scaled by each of its ``variation`` factors (lo, hi), within the model's nominal robot
    (``meta["robot"]``) scaled by its ``robot_variation_trained`` factors (a field not varied
    in training must be the nominal value)."""
    nominal = meta.get("robot")
    if not isinstance(nominal, Mapping):
        raise TableError("clock model: metadata lacks the robot it was made for ('robot')")
    trained = meta.get("robot_variation_trained") or {}
    variation = variation or {}
    for name, value in robot.items():
        if name not in nominal:
            raise TableError(f"clock model was made for another robot: field {name!r} is not "
                             "in the model's robot")
        lo_t, hi_t = trained.get(name, (1.0, 1.0))
        lo_e, hi_e = variation.get(name, (1.0, 1.0))
        ref = float(nominal[name])
        lo, hi = float(value) * lo_e, float(value) * hi_e
        tol = 1e-9 * max(abs(ref), 1.0)
        if lo < ref * lo_t - tol or hi > ref * hi_t + tol:
            raise TableError(f"clock model was made for another robot: {name} "
                             f"{lo:g}..{hi:g} (the env's value {float(value):g} x its variation "
                             f"{lo_e:g}..{hi_e:g}) lies outside the trained range "
                             f"{ref * lo_t:g}..{ref * hi_t:g} (nominal {ref:g} x {lo_t:g}.."
                             f"{hi_t:g}); build one for this robot (rhex-gym build-clock-model)"
                             " or pass clock_model=False")


class CombinedLabel:
    """Today's label (``classifier.StrideLabel``, from steady strides and the table) where it
    answers, else the clock model's, for one walk: ``update(lab, stride)`` -> (the label to
    show, the source: "table", "clock_model" or "held", the ``ClockLabel``).

    ``ids``: the table's terrain id of each ground name; ``unknown``: the wrapper's
    ``unknown`` slot exists (then an unknown clock-model stride is shown as ``UNKNOWN``; else
    the label held before stays). A table answer of ``UNKNOWN`` (a held clock's steady
    marker outside the table) is held for as long as the clock stays the same and the clock
    model's filtered top ground has not changed since: the clock model cannot tell a ground
    outside its range (it names the nearest), so it does not overwrite the table's unknown
    on the held clock's unsteady strides.

    ``table_first=False``: the clock model answers every stride, the table's steady answers
    too (for an env that draws its robot per episode, ``robot_variation``: the table's
    entries are the nominal robot's, the clock model was trained across the variation)."""

    def __init__(self, model: ClockModel, ids: Mapping[str, int], unknown: bool,
                 table_first: bool = True):
        self.labeler = ClockLabeler(model, list(ids))
        self.ids, self.unknown = dict(ids), bool(unknown)
        self.table_first = bool(table_first)
        self.reset()

    def reset(self) -> None:
        self.labeler.reset()
        self.held = -1
        self.unknown_clock: tuple | None = None  # (clock, clock-model top) of a table UNKNOWN

    def update(self, lab, stride: Mapping[str, np.ndarray]):
        cl = self.labeler.update(stride)
        if self.table_first and lab.steady and lab.stride_label != -1:  # today's path wins
            self.held = lab.held_label
            self.unknown_clock = (tuple(np.asarray(stride["gait"]).tolist()), cl.label) \
                if lab.held_label == UNKNOWN else None
            return lab, "table", cl
        if self.unknown_clock is not None:
            if self.unknown_clock == (tuple(np.asarray(stride["gait"]).tolist()),
                                      cl.label):
                return lab, "held", cl  # the table's UNKNOWN stays
            self.unknown_clock = None
        if not cl.unknown:
            self.held, source = self.ids[cl.name], "clock_model"
        elif self.unknown:
            self.held, source = UNKNOWN, "clock_model"
        else:
            source = "held"
        shown = object.__new__(type(lab))  # copy.copy(lab), at a third of its cost
        shown.__dict__.update(lab.__dict__)
        shown.held_label, shown.margin = self.held, cl.margin
        shown.unknown = lab.unknown or (cl.unknown and self.unknown)
        return shown, source, cl
