"""Hip actuation: PD on the Buehler clock, clipped to a geared DC motor's torque-speed envelope.

``dynamics.leg_step`` calls these; the stride kernel ``_stride.c`` inlines the same arithmetic.
"""

from __future__ import annotations

from ..world.params import RobotParams


def torque_limits(speed: float, robot: RobotParams) -> tuple[float, float]:
    """Linear DC-motor envelope at hip speed w [rad/s]:
    [-tau_stall (1 + w / w_nl), tau_stall (1 - w / w_nl)] [N m]."""
    ts = robot.stall_torque
    hi = ts - ts * speed / robot.no_load_speed
    return hi - 2.0 * ts, hi


def hip_torque(angle_error: float, speed_error: float, speed: float, robot: RobotParams) -> float:
    """tau = clip(-Kp phi_e - Kd dphi_e) to the motor envelope [N m] (phi_e = phi - phi_ref)."""
    lo, hi = torque_limits(speed, robot)
    tau = -robot.hip_kp * angle_error - robot.hip_kd * speed_error
    if tau > hi:
        return hi
    if tau < lo:
        return lo
    return tau


def swing_torque(angle_error: float, ref_speed: float, inertia_dt: float, base: float,
                 robot: RobotParams) -> float:
    """Hip torque of a swinging leg, with the PD's derivative term and the motor's back-EMF
    acting on the new hip speed w_n (implicit): solves m l^2 (w_n - w) / dt = tau(w_n) + m g u_x l
    for tau = clip(-Kp phi_e - Kd (w_n - w_ref)) to the envelope at w_n.

    ``inertia_dt`` = m l^2 / dt [N m s]; ``base`` = m l^2 w / dt + m g u_x l [N m].
    """
    ts, wnl, kd = robot.stall_torque, robot.no_load_speed, robot.hip_kd
    pd0 = -robot.hip_kp * angle_error + kd * ref_speed
    wn = (base + pd0) / (inertia_dt + kd)
    tau = pd0 - kd * wn
    hi = ts - ts * wn / wnl
    if tau > hi:
        wn = (base + ts) / (inertia_dt + ts / wnl)
        tau = ts - ts * wn / wnl
    elif tau < hi - 2.0 * ts:
        wn = (base - ts) / (inertia_dt + ts / wnl)
        tau = -ts - ts * wn / wnl
    return tau


def electrical_power(torque: float, speed: float, robot: RobotParams) -> float:
    """Electrical input power of the motor [W]: mechanical tau w plus winding loss tau^2 R / k_t^2.

    Negative values (regeneration) are not recovered by the driver: the energy count uses
    max(P, 0).
    """
    return torque * speed + torque * torque * robot.winding_loss_coefficient
