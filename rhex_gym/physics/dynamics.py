"""The forces of one leg and its foot for one substep: the readable reference.

Everything here is plain Python on floats; no pymunk. ``reference_loop.py`` runs it over the
substeps of a stride; the stride kernel ``_stride.c`` does exactly the same arithmetic in
compiled code, and ``tests/test_kernel.py`` pins the two bit for bit. A change here goes into
``_stride.c`` too, in the same order of operations.

Integration (docs/design_notes.md, pitfalls): pymunk moves positions with the old velocity first
(p' = p + v dt) and then velocities with the forces we set (v' = v + (g + F / m) dt). Forces are
evaluated at the predicted positions p', which makes the scheme symplectic Euler. The stiff
dampers acting on the light foot (leg damping mu along the leg, ground damping mu_g) are
integrated implicitly: the force handed to pymunk is the one that produces the implicit velocity.

Stance (paper Eq. 7, Fig. 4): a foot below the surface is pinned horizontally at its foothold
and pushed up by F_y = -k_g (f_y - h_y) - mu_g df_y/dt, never pulled (F_y >= 0). With a finite
Coulomb coefficient mu_c the pin holds while |F_x| <= mu_c F_y; beyond, the foot slides with
F_x = sign(F_x) mu_c F_y (normal force of the sticking solution) and the foothold moves with it.

Granular and viscoplastic ground (``grounds.py`` gives the sources and constants): the ground
yields once the elastic force passes F_b + k_z d (d = -h_y, the footprint depth; resistive force
theory: resistance grows from about zero with depth), and then resists with that load plus a
viscous c v (mud; c = 0 for rate-independent sand). Sideways the foot holds only up to
mu_c F_y + k_x d (RFT's horizontal stress, also growing with depth; mu_c = 0 on granular
ground unless given) plus the viscous drag c v_x while it slides. Lifting out of mud, a foot
still below the surface is held back by c v_y (suction). ``belly_force``: the body rests on,
and is dragged through, penetrable ground when it sinks to the belly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..world.params import GRAVITY, RobotParams
from .motor import electrical_power, hip_torque, swing_torque

PI = math.pi
TWO_PI = 2.0 * math.pi
# A landing counts as a touchdown only if the foot rose above this height since the last one:
# at lift-off from stiff ground the unilateral contact chatters at the micrometre scale.
TOUCHDOWN_CLEARANCE = 1e-3  # [m]


@dataclass
class FootContact:
    """Contact state of one foot, carried across substeps."""

    in_contact: bool = False
    hold_x: float = 0.0  # foothold x [m]
    stiffness: float = 0.0  # k_g of the foothold's segment [N/m]
    damping: float = 0.0  # mu_g [N s/m]
    friction: float = math.inf  # mu_c; inf: never slips
    touchdowns: int = 0  # landings after a swing above TOUCHDOWN_CLEARANCE
    slipping: bool = False
    swung: bool = True  # rose above TOUCHDOWN_CLEARANCE since the last touchdown
    bearing: float = math.inf  # F_b: load at which the ground yields at the surface [N]
    hardening: float = 0.0  # k_z: growth of the yield load with footprint depth [N/m]
    drag_hardening: float = 0.0  # k_x: growth of the sideways hold with depth [N/m]
    viscosity: float = 0.0  # c: rate-dependent resistance of viscoplastic ground [N s/m]
    footprint: float = 0.0  # h_y: bottom of the current footprint [m] (<= 0)
    yielding: bool = False


@dataclass
class LegOutput:
    foot_force: tuple[float, float]  # [N], without gravity (pymunk adds it)
    body_force: tuple[float, float]  # [N], the leg's reaction on the body
    torque: float  # hip torque [N m]
    angle_error: float  # phi - phi_ref, wrapped [rad]
    speed_error: float  # dphi - dphi_ref [rad/s]
    power: float  # motor electrical power [W]
    foot_vx: float | None = None  # touchdown: the foot's corrected horizontal velocity [m/s]


def max_stable_stiffness(damping: float, robot: RobotParams, dt: float) -> float:
    """Largest ground stiffness [N/m] the substep integrates well, with a factor 2 of margin.

    The foot on the ground is a spring (explicit, k_g + k) with implicit dampers (mu_g + mu);
    symplectic Euler stays stable while (k_g + k) dt^2 / M_f < 4 + 2 (mu_g + mu) dt / M_f.
    Beyond, a foot would be launched without any non-finite state to flag it.
    """
    m = robot.foot_mass
    limit = (4.0 + 2.0 * (damping + robot.leg_damping) * dt / m) * m / (dt * dt)
    return 0.5 * limit - robot.leg_stiffness


def belly_force(by: float, vbx: float, vby: float, robot: RobotParams,
                dt: float) -> tuple[float, float]:
    """Force [N] of penetrable ground on the body's belly (body at height ``by`` [m], velocity
    (vbx, vby) [m/s]); call it only over penetrable ground. Unilateral spring-damper
    F_y = k_b (y_b - by) - c_b v_y >= 0 below the belly height y_b; Coulomb drag
    F_x = -mu_b F_y sign(v_x), never more than stops the body within the substep.
    """
    pen = robot.belly_height - by
    if pen <= 0.0:
        return 0.0, 0.0
    fy = robot.belly_stiffness * pen - robot.belly_damping * vby
    if fy <= 0.0:
        return 0.0, 0.0
    stop = robot.body_mass / dt * abs(vbx)
    fx = robot.belly_friction * fy
    if fx > stop:
        fx = stop
    return -math.copysign(fx, vbx), fy


def hip_kinematics(rx: float, ry: float, wx: float, wy: float) -> tuple[float, float, float,
                                                                          float, float]:
    """(l, u_x, u_y, phi, dphi) of a leg with foot-minus-hip vector r and velocity w.

    u = r / l; phi = atan2(-r_x, -r_y) (0 straight down, growing as the foot moves back);
    dphi = (u_y w_x - u_x w_y) / l.
    """
    length = math.sqrt(rx * rx + ry * ry)
    ux = rx / length
    uy = ry / length
    phi = math.atan2(-rx, -ry)
    speed = (uy * wx - ux * wy) / length
    return length, ux, uy, phi, speed


def leg_step(pb: tuple[float, float], vb: tuple[float, float], pf: tuple[float, float],
             vf: tuple[float, float], ref_angle: float, ref_speed: float,
             contact: FootContact, track_lookup, robot: RobotParams, dt: float) -> LegOutput:
    """Forces of one leg for one substep (pb, pf: predicted positions; vb, vf: velocities).

    ``track_lookup(x) -> (k_g, mu_g, mu_c, F_b, k_z, k_x, c)`` gives the ground at a new
    foothold (firm ground: F_b = inf, k_z = k_x = c = 0).
    Updates ``contact`` in place.
    """
    m = robot.foot_mass
    mu = robot.leg_damping
    vx_override = None
    h = contact.footprint
    if pf[1] < h and not contact.in_contact:
        # Touchdown, located within the substep: the foot crossed the surface a fraction q of
        # the substep ago; it stops there (inelastic, horizontally pinned), so its horizontal
        # velocity is cut to what carries it to the crossing point in this substep.
        contact.in_contact = True
        q = (pf[1] - h) / (vf[1] * dt) if vf[1] < 0.0 else 0.0  # fraction of the substep in
        if q > 1.0:
            q = 1.0
        contact.hold_x = pf[0] - q * vf[0] * dt
        vx_override = vf[0] - q * vf[0]
        pf = (contact.hold_x, pf[1])
        vf = (vx_override, vf[1])
        (contact.stiffness, contact.damping, contact.friction, contact.bearing,
         contact.hardening, contact.drag_hardening, contact.viscosity) = \
            track_lookup(contact.hold_x)
        if contact.swung:
            contact.touchdowns += 1
            contact.swung = False
    rx, ry = pf[0] - pb[0], pf[1] - pb[1]
    length, ux, uy, phi, speed = hip_kinematics(rx, ry, vf[0] - vb[0], vf[1] - vb[1])
    err = phi - ref_angle
    if err >= PI:
        err -= TWO_PI
    elif err < -PI:
        err += TWO_PI
    derr = speed - ref_speed
    fs = -robot.leg_stiffness * (length - robot.leg_rest_length)
    uvb = ux * vb[0] + uy * vb[1]
    m_dt = m / dt

    if pf[1] >= h:  # airborne (or lifted inside its footprint)
        contact.in_contact = False
        contact.slipping = False
        contact.yielding = False
        if pf[1] > TOUCHDOWN_CLEARANCE:
            contact.swung = True
            contact.footprint = 0.0
        # Hip: the swinging foot is the stiffest degree of freedom, so the PD's derivative term
        # and the motor's back-EMF act on the new hip speed wn (implicit), from
        # m l^2 (wn - w) / dt = tau(wn) + m g u_x l, tau = clip(PD, envelope).
        inertia_dt = m_dt * length * length
        base = inertia_dt * speed + m * GRAVITY * ux * length
        tau = swing_torque(err, ref_speed, inertia_dt, base, robot)
        power = electrical_power(tau, speed, robot)
        ft = tau / length
        f0x = fs * ux + ft * uy
        f0y = fs * uy - ft * ux
        # Leg: implicit damping along u.
        a = mu * dt / m
        uvn = (ux * vf[0] + uy * vf[1] + (ux * f0x + uy * f0y) / m_dt - dt * GRAVITY * uy
               + a * uvb) / (1.0 + a)
        fd = -mu * (uvn - uvb)
        flx = f0x + fd * ux
        fly = f0y + fd * uy
        fgx = fgy = 0.0
        if pf[1] < 0.0 and vf[1] > 0.0:  # suction: mud holds a foot on its way out
            fgy = -contact.viscosity * vf[1]
        return LegOutput((flx + fgx, fly + fgy), (-flx, -fly), tau, err, derr, power, vx_override)

    # Stance: the hip turns with the heavy body; PD on the measured speed, clipped.
    tau = hip_torque(err, derr, speed, robot)
    power = electrical_power(tau, speed, robot)
    ft = tau / length
    f0x = fs * ux + ft * uy
    f0y = fs * uy - ft * ux

    if contact.slipping:  # re-stick where the foot is
        contact.hold_x = pf[0]
    kg, mug, muc = contact.stiffness, contact.damping, contact.friction

    # Pinned: the new horizontal velocity returns the foot to its foothold (0 while it sticks);
    # solve the vertical velocity implicitly.
    vxn = (contact.hold_x - pf[0]) / dt
    rest = m_dt * vf[1] - m * GRAVITY + f0y + mu * uy * uvb
    spring = -kg * (pf[1] - h)
    vyn = (rest - mu * uy * ux * vxn + spring) / (m_dt + mu * uy * uy + mug)
    fgy = spring - mug * vyn
    if fgy < 0.0:  # the ground never pulls
        kg = mug = spring = fgy = 0.0
        vyn = (rest - mu * uy * ux * vxn) / (m_dt + mu * uy * uy)
    contact.yielding = False
    if fgy > contact.bearing - contact.hardening * h:
        # Penetrable ground yields: the footprint bottom sinks to where the elastic force
        # equals the yield load F_b + k_z depth; the ground then resists with that load plus
        # the viscous c v (implicit, like mu_g).
        contact.yielding = True
        hn = (contact.bearing + contact.stiffness * pf[1]) / (contact.stiffness +
                                                             contact.hardening)
        if hn < h:
            h = contact.footprint = hn
        spring = contact.bearing - contact.hardening * h
        mug = contact.viscosity
        vyn = (rest - mu * uy * ux * vxn + spring) / (m_dt + mu * uy * uy + mug)
        fgy = spring - mug * vyn
    fd = -mu * (ux * vxn + uy * vyn - uvb)
    flx = f0x + fd * ux
    fly = f0y + fd * uy
    fgx = m_dt * (vxn - vf[0]) - flx
    contact.slipping = False
    hold = muc * fgy - contact.drag_hardening * h  # mu_c F_y + k_x d
    if muc < math.inf and abs(fgx) > hold:  # slide at the hold limit
        contact.slipping = True
        fgx = math.copysign(hold, fgx)
        cx = contact.viscosity  # viscous drag of the sliding foot (implicit)
        a00 = m_dt + mu * ux * ux + cx
        a01 = mu * ux * uy
        a11 = m_dt + mu * uy * uy + mug
        b0 = m_dt * vf[0] + f0x + mu * ux * uvb + fgx
        b1 = rest + spring
        det = a00 * a11 - a01 * a01
        vxn = (b0 * a11 - a01 * b1) / det
        vyn = (a00 * b1 - a01 * b0) / det
        fgx = fgx - cx * vxn
        fgy = spring - mug * vyn
        if fgy < 0.0:
            fgy = 0.0
        fd = -mu * (ux * vxn + uy * vyn - uvb)
        flx = f0x + fd * ux
        fly = f0y + fd * uy
        contact.hold_x = pf[0]
    return LegOutput((flx + fgx, fly + fgy), (-flx, -fly), tau, err, derr, power, vx_override)
