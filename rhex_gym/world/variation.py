"""Robots that vary: per-episode robot parameters drawn from ranges (domain randomisation).

A range is a pair of factors (lo, hi) applied to the nominal robot's field (``RobotParams``),
drawn uniformly once per episode, field by field in ``RobotParams``' order, from the env's
random generator. With no ranges nothing is drawn, so the env is the fixed-robot env bit for
bit.

``DEFAULT_VARIATION``, and why each range:

- ``body_mass`` x [0.8, 1.2]: a payload or a lighter build, +-20%; the mass range of Tan et al.
  (2018), *Sim-to-Real: Learning Agile Locomotion For Quadruped Robots*, Table I (80-120%).
- ``foot_mass`` x [0.8, 1.2]: the same range for the leg's moving mass (Tan et al. give their
  link masses the same 80-120%).
- ``leg_stiffness`` x [0.8, 1.2]: a RHex leg is a bent composite plate whose bending stiffness
  grows as its thickness cubed, so a +-6% thickness tolerance alone makes +-20%; wear and
  temperature add to it.
- ``leg_damping`` x [0.8, 1.2]: the leg's material damping, as uncertain as its stiffness.
- ``stall_torque``, ``no_load_speed`` x [0.85, 1.15]: motor strength. For a DC motor both scale
  with the supply voltage (tau_stall = k_t V / R, w_nl = V / k_t): a 4-cell lithium pack runs
  from 16.8 V full to about 14 V under load, +-9% about its middle, and winding resistance and
  k_t vary from motor to motor and with temperature by several per cent more. (Tan et al.
  use motor strength 80-120%.) The two are drawn independently.

The belly and the hip's PD gains are not varied by default: the belly's height is a design
value of the chassis, and the gains are software.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from .params import RobotParams

ROBOT_FIELDS = tuple(f.name for f in dataclasses.fields(RobotParams))
DEFAULT_VARIATION: dict[str, tuple[float, float]] = {
    "body_mass": (0.8, 1.2), "foot_mass": (0.8, 1.2), "leg_stiffness": (0.8, 1.2),
    "leg_damping": (0.8, 1.2), "stall_torque": (0.85, 1.15), "no_load_speed": (0.85, 1.15)}


def ranges_doc(ranges: Mapping[str, tuple[float, float]], nominal: RobotParams) -> str:
    """The ranges as a reader needs them: each field, its meaning, the factors and the values
    they give about ``nominal``, in the field's unit."""
    rows = []
    for name, (lo, hi) in ranges.items():
        unit, meaning = RobotParams.field_docs[name]
        v = getattr(nominal, name)
        rows.append(f"- {name} x [{lo:g}, {hi:g}]: {lo * v:.4g}-{hi * v:.4g} {unit} about "
                    f"{v:g} {unit} ({meaning})")
    return "\n".join(rows)


def check_variation(spec: Any) -> dict[str, tuple[float, float]]:
    """``robot_variation``: None or {} (none), ``"default"`` (``DEFAULT_VARIATION``), or a
    mapping of ``RobotParams`` field -> (lo, hi) factors, 0 < lo <= hi, finite. Errors name the
    field and the value."""
    if spec is None:
        return {}
    if isinstance(spec, str):
        if spec != "default":
            raise ValueError(f"robot_variation: must be None, 'default' or a mapping of field -> "
                             f"(lo, hi) factors, got {spec!r}")
        return dict(DEFAULT_VARIATION)
    if not isinstance(spec, Mapping):
        raise ValueError(f"robot_variation: must be None, 'default' or a mapping of field -> "
                         f"(lo, hi) factors, got {type(spec).__name__}")
    out = {}
    for name in spec:
        if name not in ROBOT_FIELDS:
            raise ValueError(f"robot_variation: {name!r} is not a RobotParams field; fields: "
                             f"{list(ROBOT_FIELDS)}")
        pair = spec[name]
        try:
            lo, hi = (float(x) for x in pair)
        except (TypeError, ValueError):
            raise ValueError(f"robot_variation[{name!r}]: must be a pair (lo, hi) of factors, "
                             f"got {pair!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi):
            raise ValueError(f"robot_variation[{name!r}]: needs finite factors with "
                             f"0 < lo <= hi, got ({lo!r}, {hi!r})")
        out[name] = (lo, hi)
    return {k: out[k] for k in ROBOT_FIELDS if k in out}  # RobotParams' order: the draw order


def fixed_values(values: Any, nominal: RobotParams,
                 what: str = "options['robot']") -> dict[str, float]:
    """``reset(options={"robot": {...}})``: fields of ``RobotParams`` and their values, checked
    (a field it does not have, or a value ``RobotParams`` refuses, names the field; ``what``:
    the argument the errors name)."""
    if not isinstance(values, Mapping):
        raise ValueError(f"{what}: must be a mapping of RobotParams field -> value, "
                         f"got {type(values).__name__}")
    unknown = [k for k in values if k not in ROBOT_FIELDS]
    if unknown:
        raise ValueError(f"{what}: {unknown} are not RobotParams fields; fields: "
                         f"{list(ROBOT_FIELDS)}")
    dataclasses.replace(nominal, **values)  # RobotParams' own checks, naming the field
    return dict(values)


def draw_robot(nominal: RobotParams, ranges: Mapping[str, tuple[float, float]],
               rng: np.random.Generator, fixed: Mapping[str, float] | None = None
               ) -> RobotParams:
    """The episode's robot: each field of ``ranges`` scaled by a uniform factor in its range
    (drawn in ``RobotParams``' field order, one draw per field), then the ``fixed`` values.
    No ranges and no fixed values: ``nominal`` itself, and nothing drawn."""
    changes = {k: getattr(nominal, k) * float(rng.uniform(lo, hi))
               for k, (lo, hi) in ranges.items()}
    changes.update(fixed or {})
    return dataclasses.replace(nominal, **changes) if changes else nominal


def robot_info(robot: RobotParams) -> dict[str, float]:
    """``info["robot"]``: the parameters in force, under ``RobotParams``' names."""
    return {k: float(getattr(robot, k)) for k in ROBOT_FIELDS}


def stiffest_case(nominal: RobotParams, ranges: Mapping[str, tuple[float, float]]
                  ) -> RobotParams:
    """The robot of the range that integrates the ground least well (``check_stiffness``): the
    lightest foot, the stiffest and least damped leg. A fixed track is checked against it, so
    that no draw can make it too stiff or too viscous at a reset."""
    worst = {"foot_mass": 0, "leg_stiffness": 1, "leg_damping": 0}  # index of lo / hi
    return dataclasses.replace(nominal, **{k: getattr(nominal, k) * ranges[k][i]
                                           for k, i in worst.items() if k in ranges})


def upper_robot(nominal: RobotParams, ranges: Mapping[str, tuple[float, float]]) -> RobotParams:
    """The nominal robot with every varied field at the top of its range (for the
    observation's bounds)."""
    return dataclasses.replace(nominal, **{k: getattr(nominal, k) * hi
                                           for k, (_, hi) in ranges.items()})


__doc__ = (__doc__ or "") + ("\n``DEFAULT_VARIATION`` about the nominal robot "
                             "(``RobotParams()``):\n\n"
                             + ranges_doc(DEFAULT_VARIATION, RobotParams()) + "\n")
