"""Hip actuation: PD on the Buehler clock, clipped to a geared DC motor's torque-speed envelope."""

from __future__ import annotations

from .params import RobotParams


def torque_limits(speed: float, robot: RobotParams) -> tuple[float, float]:
    """Linear DC-motor envelope at hip speed w [rad/s]:
    [-tau_stall (1 + w / w_nl), tau_stall (1 - w / w_nl)] [N m]."""
    hi = robot.stall_torque * (1.0 - speed / robot.no_load_speed)
    return hi - 2.0 * robot.stall_torque, hi


def hip_torque(angle_error: float, speed_error: float, speed: float, robot: RobotParams) -> float:
    """tau = clip(-Kp phi_e - Kd dphi_e) to the motor envelope [N m] (phi_e = phi - phi_ref)."""
    lo, hi = torque_limits(speed, robot)
    tau = -robot.hip_kp * angle_error - robot.hip_kd * speed_error
    return min(max(tau, lo), hi)


def electrical_power(torque: float, speed: float, robot: RobotParams) -> float:
    """Electrical input power of the motor [W]: mechanical tau w plus winding loss tau^2 R / k_t^2.

    Negative values (regeneration) are not recovered by the driver: the energy count uses
    max(P, 0).
    """
    return torque * speed + torque * torque * robot.winding_loss_coefficient
