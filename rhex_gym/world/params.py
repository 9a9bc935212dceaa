"""Robot and simulation parameters (paper Section III-A; values from docs/design_notes.md).

All quantities in SI units. Frozen dataclasses: derived values are properties, so they can
never disagree with the fields they come from.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from .field_docs import document_fields

GRAVITY = 9.81  # [m/s^2]


def _check_positive(obj: object, may_be_zero: tuple[str, ...] = ()) -> None:
    for f in fields(obj):  # type: ignore[arg-type]
        value = getattr(obj, f.name)
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and \
            math.isfinite(value) and (value > 0 or (value == 0 and f.name in may_be_zero))
        if not ok:
            kind = "a finite number >= 0" if f.name in may_be_zero else "a positive finite number"
            raise ValueError(f"{type(obj).__name__}.{f.name} must be {kind}, got {value!r}")


@document_fields({
    "body_mass": ("kg", "M_b, the body's mass (EduBot / SandBot scale; SandBot is 2.3 kg)"),
    "foot_mass": ("kg", "M_f, the mass of each foot"),
    "leg_rest_length": ("m", "l0, the leg's rest length"),
    "leg_stiffness": ("N/m", "k, the leg's spring"),
    "leg_damping": ("N s/m", "mu, the leg's damper (damping ratio about 0.2)"),
    "hip_kp": ("N m/rad", "Kp, the hip PD controller's proportional gain"),
    "hip_kd": ("N m s/rad", "Kd, its derivative gain"),
    "stall_torque": ("N m", "tau_stall, the hip motor's stall torque at the output shaft"),
    "no_load_speed": ("rad/s", "w_nl, the hip motor's no-load speed at the output shaft"),
    "belly_height": ("m", "y_b, hip height at which the belly plate touches the surface "
                     "(penetrable ground only)"),
    "belly_half_length": ("m", "the belly plate spans x +- this under the hips"),
    "belly_stiffness": ("N/m", "k_b = alpha_z A_b, resistive force theory's stress per depth "
                        "of the plate in poppy seeds (Li, Zhang and Goldman 2013)"),
    "belly_damping": ("N s/m", "c_b, the belly's damper (ratio 0.63 with the body mass)"),
    "belly_friction": ("-", "mu_b, Coulomb coefficient of the plate on grains (tan 22 deg)"),
})
@dataclass(frozen=True)
class RobotParams:
    """The Biped RHex (paper Fig. 3): point body, two point feet, prismatic legs, DC-motor hips.

    Each virtual leg stands for one tripod of a RHex-class hexapod.
    """

    body_mass: float = 2.5  # M_b [kg] (EduBot/SandBot scale; SandBot is 2.3 kg)
    foot_mass: float = 0.05  # M_f [kg]
    leg_rest_length: float = 0.15  # l0 [m]
    leg_stiffness: float = 6000.0  # k [N/m]
    leg_damping: float = 49.0  # mu [N s/m], leg damping ratio about 0.2
    hip_kp: float = 20.0  # Kp [N m/rad]
    hip_kd: float = 0.4  # Kd [N m s/rad]
    stall_torque: float = 6.0  # tau_stall [N m], at the output shaft
    no_load_speed: float = 31.0  # w_nl [rad/s], at the output shaft
    # The belly (only over penetrable ground, ``dynamics.belly_force``): a flat plate of
    # 0.20 x 0.20 m centred under the hips. It touches the surface when the hips are this low,
    # above the fall height (0.05 m), so a body resting on the medium has not fallen.
    belly_height: float = 0.07  # y_b [m], hip height at which the belly touches the surface
    belly_half_length: float = 0.10  # [m], the belly spans x +- this
    # k_b = alpha_z A_b: RFT's stress per depth for a horizontal plate pushed down into loosely
    # packed poppy seeds, alpha_z = 0.254 N/cm^3 (Li, Zhang and Goldman, Science 2013, Table
    # S2), over A_b = 0.04 m^2: 1.0e4 N/m.
    belly_stiffness: float = 1.0e4  # k_b [N/m]
    belly_damping: float = 200.0  # c_b [N s/m], damping ratio 0.63 with the body mass
    belly_friction: float = 0.4  # mu_b, plate on grains: tan 22 deg (glass beads 21 deg, Li 2013)

    def __post_init__(self) -> None:
        _check_positive(self, may_be_zero=("leg_damping", "hip_kp", "hip_kd"))

    @property
    def total_mass(self) -> float:
        """M_b + 2 M_f [kg]."""
        return self.body_mass + 2.0 * self.foot_mass

    @property
    def winding_loss_coefficient(self) -> float:
        """R / k_t^2 of the motor [W/(N m)^2] = w_nl / tau_stall, from the linear DC-motor model.

        Stall: tau_stall = k_t V / R; no load: w_nl = V / k_t, hence R / k_t^2 = w_nl / tau_stall.
        """
        return self.no_load_speed / self.stall_torque


@document_fields({
    "dt": ("s", "the fixed substep; dt <= 2 ms is needed at 30000 N/m (design notes)"),
    "trace_period": ("s", "sampling period of info['stride'] (1 kHz), a whole multiple of dt"),
})
@dataclass(frozen=True)
class SimParams:
    """Integration settings. dt must divide the trace sample period exactly."""

    dt: float = 0.0005  # fixed substep [s]; dt <= 2 ms is needed at 30000 N/m (design notes)
    trace_period: float = 0.001  # sampling period of info["stride"] [s] (1 kHz)

    def __post_init__(self) -> None:
        _check_positive(self)
        ratio = self.trace_period / self.dt
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(f"SimParams.trace_period ({self.trace_period!r} s) must be a whole "
                             f"multiple of SimParams.dt ({self.dt!r} s)")

    @property
    def substeps_per_sample(self) -> int:
        """Substeps between two trace samples."""
        return round(self.trace_period / self.dt)
