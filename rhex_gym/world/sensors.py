"""What the hip encoders report: the sensor model of the observation and the classifier.

The physics always uses the true state; the sensor model changes only what the robot measures
of it: ``info["stride"]`` (then ``info["stride_true"]`` holds the true trace), the Poincare
sample and the observation. The torque channel is the motor driver's command and is left as
it is.

A measured hip angle is the true one plus the hip's zero offset (drawn once per episode,
uniform in [-offset, offset], each hip on its own) plus white noise, then rounded to the
encoder's counts. A measured hip speed is, as on the robot, the encoder difference over each
trace sample (so quantisation and noise reach it), plus its own white noise if given.

``DEFAULT_SENSOR``, and why:

- ``counts_per_rev`` = 16384: a 14-bit absolute magnetic encoder on the hip's output shaft
  (0.38 mrad a count), the common choice of small legged robots; a motor-side quadrature
  encoder behind a gearbox resolves finer;
- ``angle_noise`` = 0.5 mrad (one standard deviation): about one count of electrical jitter;
- ``speed_noise`` = 0: the speed is the encoder difference, whose noise the two lines above
  already make (0.38 mrad over a 1 ms sample is a 0.38 rad/s step);
- ``offset`` = 0.01 rad: a leg's zero set by hand against a jig, to about half a degree.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from .field_docs import document_fields
from .stride_trace import StrideTrace

TWO_PI = 2.0 * math.pi


@document_fields({
    "angle_noise": ("rad", "standard deviation of white noise on each hip-angle sample"),
    "speed_noise": ("rad/s", "the same on each hip-speed sample, beyond the difference"),
    "counts_per_rev": ("counts", "encoder counts per revolution (0: no quantisation)"),
    "offset": ("rad", "each hip's zero offset, drawn uniformly in [-offset, offset] per "
               "episode"),
})
@dataclass(frozen=True)
class SensorModel:
    """The hip encoders: what ``sensor=`` of the env measures (``DEFAULT_SENSOR``: 14-bit
    encoders, 0.5 mrad noise, +-0.01 rad zero offsets)."""

    angle_noise: float = 0.0  # [rad], standard deviation of white noise on each angle sample
    speed_noise: float = 0.0  # [rad/s], the same on each speed sample, beyond the difference
    counts_per_rev: int = 0  # encoder counts per revolution (0: no quantisation)
    offset: float = 0.0  # [rad], each hip's zero offset drawn in [-offset, offset] per episode

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) \
                and v >= 0 and (f.name != "counts_per_rev" or float(v).is_integer())
            if not ok:
                kind = "a whole number >= 0" if f.name == "counts_per_rev" else \
                    "a finite number >= 0"
                raise ValueError(f"SensorModel.{f.name} must be {kind}, got {v!r}")

    @property
    def count(self) -> float:
        """One encoder count [rad] (0: none)."""
        return TWO_PI / self.counts_per_rev if self.counts_per_rev else 0.0


DEFAULT_SENSOR = SensorModel(angle_noise=5e-4, speed_noise=0.0, counts_per_rev=16384,
                             offset=0.01)


def check_sensor(spec: Any) -> SensorModel | None:
    """``sensor``: None (perfect sensors), ``"default"`` (``DEFAULT_SENSOR``), a
    ``SensorModel``, or a mapping of its fields."""
    if spec is None:
        return None
    if isinstance(spec, SensorModel):
        return spec
    if spec == "default":
        return DEFAULT_SENSOR
    if isinstance(spec, Mapping):
        names = [f.name for f in fields(SensorModel)]
        unknown = [k for k in spec if k not in names]
        if unknown:
            raise ValueError(f"sensor: {unknown} are not SensorModel fields; fields: {names}")
        return SensorModel(**spec)
    raise ValueError(f"sensor: must be None, 'default', a SensorModel or a mapping of its "
                     f"fields, got {spec!r}")


def draw_offsets(model: SensorModel | None, rng: np.random.Generator) -> np.ndarray:
    """Each hip's zero offset for an episode [rad], (2,); nothing drawn without an offset."""
    if model is None or model.offset == 0.0:
        return np.zeros(2)
    return rng.uniform(-model.offset, model.offset, size=2)


def measure(model: SensorModel, angle: np.ndarray, period: float, offsets: np.ndarray,
            rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(measured angles (n + 1, 2), measured speeds (n, 2)) of the true hip angles ``angle``
    [rad] at the n + 1 sample times of a stride, ``period`` [s] apart. Draws the angle noise
    (n + 1, 2), then the speed noise (n, 2), each only where its level is > 0."""
    out = angle + offsets
    if model.angle_noise > 0.0:
        out = out + model.angle_noise * rng.standard_normal(angle.shape)
    if model.counts_per_rev:
        out = np.round(out / model.count) * model.count
    speed = np.diff(out, axis=0) / period
    if model.speed_noise > 0.0:
        speed = speed + model.speed_noise * rng.standard_normal(speed.shape)
    return out, speed


def measure_reset(model: SensorModel, sample: np.ndarray, ref: np.ndarray,
                  offsets: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A measured Poincare sample at a reset: the true (e_1, e_2, de_1, de_2) [rad, rad/s],
    whose angles are those of the clock reference ``ref`` (2,) plus the errors, measured as a
    stride's angles; the speed errors get the speed noise (the reset has no difference)."""
    angle, _ = measure(model, (ref + sample[:2])[None], 1.0, offsets, rng)
    out = sample.copy()
    out[:2] = angle[0] - ref
    if model.speed_noise > 0.0:
        out[2:] = out[2:] + model.speed_noise * rng.standard_normal(2)
    return out


def measured_trace(model: SensorModel, trace, period: float, offsets: np.ndarray,
                   rng: np.random.Generator):
    """The ``StrideTrace`` the encoders give of the true ``trace``: its hip angles, end angles
    and hip speeds measured (``measure``); every other channel as it is."""
    angle = np.concatenate([trace["hip_angle"], trace["end_angle"][None]])
    measured, speed = measure(model, angle, period, offsets, rng)
    return StrideTrace({**trace, "hip_angle": measured[:-1], "hip_speed": speed,
                        "end_angle": measured[-1]})
