"""The proprioceptive observation: one spec from which the bounds, the docstring table and
the name -> slice map all come.

Everything here is what hip encoders, motor drivers and the clock give over one stride.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .world.grounds import privileged_values  # noqa: F401 (the fields' values)
from .world.params import RobotParams


@dataclass(frozen=True)
class ObsField:
    name: str
    size: int
    low: float
    high: float
    unit: str
    description: str


def proprio_fields(robot: RobotParams) -> tuple[ObsField, ...]:
    tau_max = 2.0 * robot.stall_torque
    return (
        ObsField("hip_angle_error_rms", 2, 0.0, math.pi, "rad",
                 "RMS of phi - phi_ref over the stride, per leg"),
        ObsField("hip_speed_error_rms", 2, 0.0, 100.0, "rad/s",
                 "RMS of dphi - dphi_ref over the stride, per leg"),
        ObsField("hip_torque_rms", 2, 0.0, tau_max, "N m", "RMS hip torque over the stride"),
        ObsField("hip_angle_error_reset", 2, -math.pi, math.pi, "rad",
                 "phi - phi_ref at the clock reset ending the stride (Poincare sample)"),
        ObsField("hip_speed_error_reset", 2, -100.0, 100.0, "rad/s",
                 "dphi - dphi_ref at the clock reset ending the stride (Poincare sample)"),
        ObsField("motor_energy", 1, 0.0, 500.0, "J", "electrical energy of both motors"),
        ObsField("gait", 4, -math.pi, 5.0, "s, -, rad, rad",
                 "gait of the stride: t_c, duty, phi_s, phi_0"),
    )


PRIVILEGED_FIELDS = (
    ObsField("log10_stiffness", 1, 0.0, 9.0, "log10(N/m)",
             "true ground stiffness under the body (privileged=True only)"),
    ObsField("bearing", 1, 0.0, 1000.0, "N", "true bearing capacity F_b; 0 on firm ground"),
    ObsField("hardening", 1, 0.0, 1e5, "N/m", "true yield-load growth with depth k_p"),
    ObsField("friction", 1, 0.0, 2.0, "-", "true Coulomb coefficient; 2 where it never slips"),
)


PREVIEW_FIELDS = tuple(  # the same ground properties, privileged_preview metres ahead
    ObsField(f.name + "_ahead", f.size, f.low, f.high, f.unit,
             f.description.replace("under the body (privileged=True only)", "ahead")
             + " (privileged_preview ahead of the body)")
    for f in PRIVILEGED_FIELDS)


def layout(fields: tuple[ObsField, ...]) -> dict[str, slice]:
    """Name -> slice into the flat observation vector."""
    out, i = {}, 0
    for f in fields:
        out[f.name] = slice(i, i + f.size)
        i += f.size
    return out


def bounds(fields: tuple[ObsField, ...]) -> tuple[np.ndarray, np.ndarray]:
    low = np.concatenate([np.full(f.size, f.low, np.float32) for f in fields])
    high = np.concatenate([np.full(f.size, f.high, np.float32) for f in fields])
    return low, high


def markdown_table(fields: tuple[ObsField, ...]) -> str:
    rows = ["| Num | Observation | Min | Max | Unit |", "|---|---|---|---|---|"]
    i = 0
    for f in fields:
        idx = f"{i}" if f.size == 1 else f"{i}-{i + f.size - 1}"
        rows.append(f"| {idx} | {f.name}: {f.description} | {f.low:g} | {f.high:g} | {f.unit} |")
        i += f.size
    return "\n".join(rows)
