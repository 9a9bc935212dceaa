"""The hot path: one stride of substeps, reaching below pymunk's public API.

This is the only module that touches pymunk internals (``pymunk._chipmunk_cffi``): the state of
all three bodies is read in one batch call, the forces written in one, and ``cpSpaceStep`` is
called directly. The physics is ``dynamics.leg_step`` inlined for both legs, with the same
arithmetic in the same order; ``tests/test_lean_substep.py`` checks that ``run_stride`` with
``plain_api=True`` (``body.position``, ``body.force``, ``space.step``, ``dynamics.leg_step``) gives
bit-identical trajectories. The two legs are written out rather than looped over because a
Python call per leg costs more than the rest of the leg's arithmetic (see benchmark_env.py).
"""

from __future__ import annotations

import math
from array import array
from dataclasses import dataclass

import pymunk
import pymunk.batch
from pymunk._chipmunk_cffi import ffi, lib

from .dynamics import FootContact, leg_step
from .params import GRAVITY

PI = math.pi
TWO_PI = 2.0 * math.pi


class BatchIO:
    """Pre-built batch read of (position, velocity) and write of force for a space's bodies."""

    def __init__(self, space: pymunk.Space, n_bodies: int):
        self.space_ptr = space._space
        fields_get = pymunk.batch.BodyFields.POSITION | pymunk.batch.BodyFields.VELOCITY
        self._get_buf = pymunk.batch.Buffer()
        self.get_data = ffi.new("pmBatchedData *")
        self.get_data.fields = fields_get.value
        self.get_data.floatArray = self._get_buf._float_arr
        self.get_data.intArray = self._get_buf._int_arr
        self.get_iter = ffi.addressof(lib, "pmSpaceBodyGetIteratorFuncBatched")
        self.get_array = self._get_buf._float_arr
        self.read()
        if self.get_array.num != 4 * n_bodies:
            raise RuntimeError("pymunk batch layout changed: expected 4 floats per body")
        self.state = memoryview(ffi.buffer(self.get_array.arr, 8 * 4 * n_bodies)).cast("d")

        self.forces = array("d", [0.0] * (2 * n_bodies))
        self._set_buf = pymunk.batch.Buffer()
        self._set_buf.set_float_buf(self.forces)
        self.set_data = ffi.new("pmBatchedData *")
        self.set_data.fields = pymunk.batch.BodyFields.FORCE.value
        self.set_data.floatArray = self._set_buf._float_arr
        self.set_data.intArray = self._set_buf._int_arr
        self.set_iter = ffi.addressof(lib, "pmSpaceBodySetIteratorFuncBatched")
        self.set_array = self._set_buf._float_arr

    def read(self) -> None:
        self.get_array.num = 0
        lib.cpSpaceEachBody(self.space_ptr, self.get_iter, self.get_data)


@dataclass
class StrideLog:
    """What one stride returns besides the new pymunk state."""

    samples: list  # per trace sample: (e1, e2, de1, de2, tau1, tau2)
    energy: float  # motor electrical energy, max(P, 0) integrated [J]
    n_done: int  # substeps completed
    fell: bool
    diverged: bool
    min_body_height: float  # [m]
    min_foot_height: float  # deepest foot position (sink) [m]
    slip_substeps: int


def run_stride(bodies, space, io: BatchIO, contacts: tuple[FootContact, FootContact],
               table, robot, dt: float, sample_every: int, track_lookup,
               fall_height: float, plain_api: bool = False) -> StrideLog:
    """Integrate one clock period. ``table`` is a ``gait.ClockTable`` with n_substeps substeps."""
    body, foot1, foot2 = bodies
    m = robot.foot_mass
    mu = robot.leg_damping
    k = robot.leg_stiffness
    l0 = robot.leg_rest_length
    kp = robot.hip_kp
    kd = robot.hip_kd
    ts = robot.stall_torque
    ts2 = 2.0 * ts
    wnl = robot.no_load_speed
    rloss = robot.winding_loss_coefficient
    m_dt = m / dt
    a = mu * dt / m
    a1 = 1.0 + a
    dtg = dt * GRAVITY
    mg = m * GRAVITY
    ref1, ref2 = table.angle
    rsp1, rsp2 = table.speed
    c1, c2 = contacts
    in1, hx1, kg1, mug1, muc1 = c1.in_contact, c1.hold_x, c1.stiffness, c1.damping, c1.friction
    in2, hx2, kg2, mug2, muc2 = c2.in_contact, c2.hold_x, c2.stiffness, c2.damping, c2.friction
    td1, td2 = c1.touchdowns, c2.touchdowns
    sl1 = sl2 = False
    state = io.state
    forces = io.forces
    sp = io.space_ptr
    each = lib.cpSpaceEachBody
    get_it, get_data, get_arr = io.get_iter, io.get_data, io.get_array
    set_it, set_data, set_arr = io.set_iter, io.set_data, io.set_array
    cp_step = lib.cpSpaceStep
    sqrt, atan2, copysign = math.sqrt, math.atan2, math.copysign
    samples = []
    append = samples.append
    energy = 0.0
    min_by = math.inf
    min_fy = math.inf
    slips = 0
    fell = diverged = False
    i = 0
    n = table.n_substeps
    try:
        for i in range(n):
            if plain_api:
                p, v = body.position, body.velocity
                bx, by, bvx, bvy = p.x, p.y, v.x, v.y
                p, v = foot1.position, foot1.velocity
                ax, ay, avx, avy = p.x, p.y, v.x, v.y
                p, v = foot2.position, foot2.velocity
                cx, cy, cvx, cvy = p.x, p.y, v.x, v.y
            else:
                get_arr.num = 0
                each(sp, get_it, get_data)
                bx, by, bvx, bvy, ax, ay, avx, avy, cx, cy, cvx, cvy = state
            # predicted positions (what pymunk's position update will give)
            bx += bvx * dt
            by += bvy * dt
            ax += avx * dt
            ay += avy * dt
            cx += cvx * dt
            cy += cvy * dt
            if by < min_by:
                min_by = by
                if by < fall_height:
                    fell = True
                    break
            if plain_api:
                o1 = leg_step((bx, by), (bvx, bvy), (ax, ay), (avx, avy), ref1[i], rsp1[i],
                              c1, track_lookup, robot, dt)
                o2 = leg_step((bx, by), (bvx, bvy), (cx, cy), (cvx, cvy), ref2[i], rsp2[i],
                              c2, track_lookup, robot, dt)
                body.force = (o1.body_force[0] + o2.body_force[0],
                              o1.body_force[1] + o2.body_force[1])
                foot1.force = o1.foot_force
                foot2.force = o2.foot_force
                space.step(dt)
                if o1.power > 0.0:
                    energy += o1.power * dt
                if o2.power > 0.0:
                    energy += o2.power * dt
                if c1.slipping or c2.slipping:
                    slips += 1
                if ay < min_fy:
                    min_fy = ay
                if cy < min_fy:
                    min_fy = cy
                if i % sample_every == 0:
                    append((o1.angle_error, o2.angle_error, o1.speed_error, o2.speed_error,
                            o1.torque, o2.torque))
                continue

            uvb = 0.0  # (assigned per leg below)
            # ---------------- leg 1 ----------------
            rx = ax - bx
            ry = ay - by
            wx = avx - bvx
            wy = avy - bvy
            length = sqrt(rx * rx + ry * ry)
            ux = rx / length
            uy = ry / length
            speed = (uy * wx - ux * wy) / length
            e1 = atan2(-rx, -ry) - ref1[i]
            if e1 >= PI:
                e1 -= TWO_PI
            elif e1 < -PI:
                e1 += TWO_PI
            d1 = speed - rsp1[i]
            hi = ts - ts * speed / wnl
            lo = hi - ts2
            t1 = -kp * e1 - kd * d1
            if t1 > hi:
                t1 = hi
            elif t1 < lo:
                t1 = lo
            pw = t1 * speed + t1 * t1 * rloss
            if pw > 0.0:
                energy += pw * dt
            fs = -k * (length - l0)
            ft = t1 / length
            f0x = fs * ux + ft * uy
            f0y = fs * uy - ft * ux
            uvb = ux * bvx + uy * bvy
            if ay >= 0.0:
                in1 = False
                sl1 = False
                uvn = (ux * avx + uy * avy + (ux * f0x + uy * f0y) / m_dt - dtg * uy
                       + a * uvb) / a1
                fd = -mu * (uvn - uvb)
                l1x = f0x + fd * ux
                l1y = f0y + fd * uy
                g1x = g1y = 0.0
            else:
                if ay < min_fy:
                    min_fy = ay
                if not in1:
                    in1 = True
                    hx1 = ax
                    kg1, mug1, muc1 = track_lookup(ax)
                    td1 += 1
                kg, mug = kg1, mug1
                rest = m_dt * avy - mg + f0y + mu * uy * (ux * bvx + uy * bvy)
                spring = -kg * ay
                vyn = (rest + spring) / (m_dt + mu * uy * uy + mug)
                g1y = spring - mug * vyn
                if g1y < 0.0:
                    kg = mug = spring = g1y = 0.0
                    vyn = rest / (m_dt + mu * uy * uy)
                fd = -mu * (uy * vyn - uvb)
                l1x = f0x + fd * ux
                l1y = f0y + fd * uy
                g1x = -m_dt * avx - l1x
                sl1 = False
                if abs(g1x) > muc1 * g1y:
                    sl1 = True
                    g1x = copysign(muc1 * g1y, g1x)
                    a00 = m_dt + mu * ux * ux
                    a01 = mu * ux * uy
                    a11 = m_dt + mu * uy * uy + mug
                    b0 = m_dt * avx + f0x + mu * ux * uvb + g1x
                    b1 = rest + spring
                    det = a00 * a11 - a01 * a01
                    vxn = (b0 * a11 - a01 * b1) / det
                    vyn = (a00 * b1 - a01 * b0) / det
                    g1y = spring - mug * vyn
                    if g1y < 0.0:
                        g1y = 0.0
                    fd = -mu * (ux * vxn + uy * vyn - uvb)
                    l1x = f0x + fd * ux
                    l1y = f0y + fd * uy
                    hx1 = ax
            # ---------------- leg 2 ----------------
            rx = cx - bx
            ry = cy - by
            wx = cvx - bvx
            wy = cvy - bvy
            length = sqrt(rx * rx + ry * ry)
            ux = rx / length
            uy = ry / length
            speed = (uy * wx - ux * wy) / length
            e2 = atan2(-rx, -ry) - ref2[i]
            if e2 >= PI:
                e2 -= TWO_PI
            elif e2 < -PI:
                e2 += TWO_PI
            d2 = speed - rsp2[i]
            hi = ts - ts * speed / wnl
            lo = hi - ts2
            t2 = -kp * e2 - kd * d2
            if t2 > hi:
                t2 = hi
            elif t2 < lo:
                t2 = lo
            pw = t2 * speed + t2 * t2 * rloss
            if pw > 0.0:
                energy += pw * dt
            fs = -k * (length - l0)
            ft = t2 / length
            f0x = fs * ux + ft * uy
            f0y = fs * uy - ft * ux
            uvb = ux * bvx + uy * bvy
            if cy >= 0.0:
                in2 = False
                sl2 = False
                uvn = (ux * cvx + uy * cvy + (ux * f0x + uy * f0y) / m_dt - dtg * uy
                       + a * uvb) / a1
                fd = -mu * (uvn - uvb)
                l2x = f0x + fd * ux
                l2y = f0y + fd * uy
                g2x = g2y = 0.0
            else:
                if cy < min_fy:
                    min_fy = cy
                if not in2:
                    in2 = True
                    hx2 = cx
                    kg2, mug2, muc2 = track_lookup(cx)
                    td2 += 1
                kg, mug = kg2, mug2
                rest = m_dt * cvy - mg + f0y + mu * uy * (ux * bvx + uy * bvy)
                spring = -kg * cy
                vyn = (rest + spring) / (m_dt + mu * uy * uy + mug)
                g2y = spring - mug * vyn
                if g2y < 0.0:
                    kg = mug = spring = g2y = 0.0
                    vyn = rest / (m_dt + mu * uy * uy)
                fd = -mu * (uy * vyn - uvb)
                l2x = f0x + fd * ux
                l2y = f0y + fd * uy
                g2x = -m_dt * cvx - l2x
                sl2 = False
                if abs(g2x) > muc2 * g2y:
                    sl2 = True
                    g2x = copysign(muc2 * g2y, g2x)
                    a00 = m_dt + mu * ux * ux
                    a01 = mu * ux * uy
                    a11 = m_dt + mu * uy * uy + mug
                    b0 = m_dt * cvx + f0x + mu * ux * uvb + g2x
                    b1 = rest + spring
                    det = a00 * a11 - a01 * a01
                    vxn = (b0 * a11 - a01 * b1) / det
                    vyn = (a00 * b1 - a01 * b0) / det
                    g2y = spring - mug * vyn
                    if g2y < 0.0:
                        g2y = 0.0
                    fd = -mu * (ux * vxn + uy * vyn - uvb)
                    l2x = f0x + fd * ux
                    l2y = f0y + fd * uy
                    hx2 = cx
            if sl1 or sl2:
                slips += 1
            # ---------------- write forces, step ----------------
            forces[0] = -l1x + -l2x
            forces[1] = -l1y + -l2y
            forces[2] = l1x + g1x
            forces[3] = l1y + g1y
            forces[4] = l2x + g2x
            forces[5] = l2y + g2y
            set_arr.num = 0
            each(sp, set_it, set_data)
            cp_step(sp, dt)
            if i % sample_every == 0:
                append((e1, e2, d1, d2, t1, t2))
        else:
            i = n
    except (ZeroDivisionError, OverflowError, ValueError):
        diverged = True
    if not plain_api:
        c1.in_contact, c1.hold_x, c1.stiffness, c1.damping, c1.friction = in1, hx1, kg1, mug1, muc1
        c2.in_contact, c2.hold_x, c2.stiffness, c2.damping, c2.friction = in2, hx2, kg2, mug2, muc2
        c1.touchdowns, c2.touchdowns = td1, td2
        c1.slipping, c2.slipping = sl1, sl2
    return StrideLog(samples, energy, i, fell, diverged, min_by, min_fy, slips)
