"""The hot path: one stride of substeps, reaching below pymunk's public API.

This is the only module that touches pymunk internals. Each body's position, velocity and
force (``cpVect p, v, f``, contiguous in Chipmunk's ``cpBody``) are read and written through a
memoryview on the body's own memory, found at construction by a probe that writes sentinel
values through the public API and checks every field (``BodyViews``); Chipmunk's
``cpSpaceStep`` is called directly. If the probe fails (another pymunk build), ``run_stride``
falls back to the plain-API loop with a warning.

The physics is ``dynamics.leg_step`` inlined for both legs, with the same arithmetic in the same
order; ``tests/test_lean_substep.py`` checks that the lean loop and ``run_stride_plain``
(``body.position``, ``body.force``, ``space.step``, ``dynamics.leg_step``) give bit-identical
trajectories. The two legs are written out rather than looped over because a Python call per
leg costs about as much as the rest of the leg's arithmetic (benchmark_env.py measures both).

Statements that only matter on penetrable (``# soil``) or slippery (``# slip``) ground are
tagged; ``run_stride_compliant``, used on tracks of the paper's Eq. 7 ground only, is
``run_stride`` recompiled without them (``specialise``), so the two cannot drift apart.
"""

from __future__ import annotations

import inspect
import linecache
import math
import textwrap
import warnings
from dataclasses import dataclass

import pymunk
from pymunk._chipmunk_cffi import ffi, lib

from .dynamics import TOUCHDOWN_CLEARANCE, FootContact, belly_force, leg_step
from .params import GRAVITY

PI = math.pi
TWO_PI = 2.0 * math.pi
_PROBE_DOUBLES = 16  # cpBody starts with 2 function pointers and 6 doubles before p


class BodyViews:
    """Per body, a memoryview of (p.x, p.y, v.x, v.y) and one of (f.x, f.y); or ``ok = False``."""

    def __init__(self, bodies: tuple[pymunk.Body, ...]):
        self.bodies = bodies  # keeps the memory alive
        self.views: tuple[memoryview, ...] = ()
        self.force_views: tuple[memoryview, ...] = ()
        self.ok = False
        try:
            offset = self._probe(bodies[0])
            base = [ffi.cast("char *", b._body) + 8 * offset for b in bodies]
            self.views = tuple(memoryview(ffi.buffer(p, 32)).cast("d") for p in base)
            self.force_views = tuple(memoryview(ffi.buffer(p + 32, 16)).cast("d") for p in base)
            self.ok = all(self._check(b, v, f) for b, v, f in zip(bodies, self.views,
                                                                 self.force_views, strict=True))
        except Exception:  # noqa: BLE001 - any failure means: use the public API
            self.ok = False

    @staticmethod
    def _probe(body: pymunk.Body) -> int:
        saved = (body.position, body.velocity, body.force)
        sentinel = (1.234567e-3, 2.345678e-3, 3.456789e-3, 4.567891e-3, 5.678912e-3, 6.789123e-3)
        body.position, body.velocity, body.force = sentinel[0:2], sentinel[2:4], sentinel[4:6]
        raw = memoryview(ffi.buffer(ffi.cast("char *", body._body), 8 * _PROBE_DOUBLES)).cast("d")
        values = raw.tolist()
        body.position, body.velocity, body.force = saved
        for i in range(_PROBE_DOUBLES - 5):
            if tuple(values[i:i + 6]) == sentinel:
                return i
        raise RuntimeError("cpBody layout not recognised")

    @staticmethod
    def _check(body: pymunk.Body, view: memoryview, force: memoryview) -> bool:
        p, v, f = body.position, body.velocity, body.force
        return tuple(view) + tuple(force) == (p.x, p.y, v.x, v.y, f.x, f.y)


@dataclass
class StrideLog:
    """What one stride returns besides the new pymunk state."""

    samples: list  # at each trace sample time after the start: (e1, e2, tau1, tau2)
    energy: float  # motor electrical energy, max(P, 0) integrated [J]
    n_done: int  # substeps completed
    fell: bool
    diverged: bool
    min_foot_height: float  # deepest foot position in contact (sink) [m]; inf: no contact
    slip_substeps: int
    belly_substeps: int = 0  # substeps with the belly on penetrable ground
    energy_sum: float = 0.0  # sum of max(P, 0) over the substeps [W] (energy = energy_sum dt)


def run_stride(bodies, space, views: BodyViews, contacts: tuple[FootContact, FootContact],
               table, robot, dt: float, track_lookup, fall_height: float,
               belly_lookup, energy_sum: float = 0.0) -> StrideLog:
    """Integrate one clock period (``table``: a ``gait.ClockTable``) on the lean path.

    ``belly_lookup(x) -> bool``: penetrable ground under the belly of a body at x [m].
    ``table`` may be a part of a stride (``rows`` a slice of the table's, ``n_substeps`` the
    index after its last row), continued with the ``energy_sum`` of the parts before it."""
    if not views.ok:
        warnings.warn("rhex_gym: pymunk body layout not recognised; using the slower plain-API "
                      "substep", RuntimeWarning, stacklevel=2)
        return run_stride_plain(bodies, space, contacts, table, robot, dt, track_lookup,
                                fall_height, belly_lookup)
    m = robot.foot_mass
    mu = robot.leg_damping
    k = robot.leg_stiffness
    l0 = robot.leg_rest_length
    kp = robot.hip_kp
    nkp, nk, nmu = -kp, -k, -mu  # (-kp) * e is what -kp * e computes
    kd = robot.hip_kd
    ts = robot.stall_torque
    ts2 = 2.0 * ts
    ts_wnl = ts / robot.no_load_speed
    wnl = robot.no_load_speed
    rloss = robot.winding_loss_coefficient
    m_dt = m / dt
    a = mu * dt / m
    a1 = 1.0 + a
    dtg = dt * GRAVITY
    mg = m * GRAVITY
    c1, c2 = contacts
    in1, hx1, kg1, mug1, muc1 = c1.in_contact, c1.hold_x, c1.stiffness, c1.damping, c1.friction
    in2, hx2, kg2, mug2, muc2 = c2.in_contact, c2.hold_x, c2.stiffness, c2.damping, c2.friction
    fb1, kh1, kx1, vis1, h1, yd1 = (c1.bearing, c1.hardening, c1.drag_hardening, c1.viscosity,
                                    c1.footprint, c1.yielding)
    fb2, kh2, kx2, vis2, h2, yd2 = (c2.bearing, c2.hardening, c2.drag_hardening, c2.viscosity,
                                    c2.footprint, c2.yielding)
    belly = robot.belly_height
    kb, cb, mub = robot.belly_stiffness, robot.belly_damping, robot.belly_friction
    mb_dt = robot.body_mass / dt
    bellies = 0
    td1, td2 = c1.touchdowns, c2.touchdowns
    sl1, sl2 = c1.slipping, c2.slipping
    sw1, sw2 = c1.swung, c2.swung
    clearance = TOUCHDOWN_CLEARANCE
    vb, va, vc = views.views
    fb, fa, fc = views.force_views
    sp = space._space
    cp_step = lib.cpSpaceStep
    sqrt, atan2, copysign = math.sqrt, math.atan2, math.copysign
    inf = math.inf
    samples = []
    append = samples.append
    energy = energy_sum
    min_fy = math.inf
    slips = 0
    fell = diverged = False
    i = 0
    n = table.n_substeps
    try:
        for i, r1, r2, s1, s2, rec in table.rows:  # noqa: B007 (i is read after the loop)
            bx, by, bvx, bvy = vb
            ax, ay, avx, avy = va
            cx, cy, cvx, cvy = vc
            # predicted positions (what pymunk's position update will give)
            bx += bvx * dt
            by += bvy * dt
            ax += avx * dt
            ay += avy * dt
            cx += cvx * dt
            cy += cvy * dt
            if by < fall_height:
                fell = True
                break
            # ---------------- leg 1 ----------------
            if ay < h1 and not in1:  # touchdown, located within the substep
                in1 = True
                q = (ay - h1) / (avy * dt) if avy < 0.0 else 0.0
                if q > 1.0:
                    q = 1.0
                hx1 = ax - q * avx * dt
                avx = avx - q * avx
                va[2] = avx
                ax = hx1
                kg1, mug1, muc1, fb1, kh1, kx1, vis1 = track_lookup(hx1)
                if sw1:
                    td1 += 1
                    sw1 = False
            rx = ax - bx
            ry = ay - by
            wx = avx - bvx
            wy = avy - bvy
            length = sqrt(rx * rx + ry * ry)
            ux = rx / length
            uy = ry / length
            speed = (uy * wx - ux * wy) / length
            e1 = atan2(-rx, -ry) - r1
            if e1 >= PI:
                e1 -= TWO_PI
            elif e1 < -PI:
                e1 += TWO_PI
            fs = nk * (length - l0)
            uvb = ux * bvx + uy * bvy
            if ay >= h1:
                in1 = False
                sl1 = False  # slip
                yd1 = False  # soil
                if ay > clearance:
                    sw1 = True
                    h1 = 0.0
                inertia_dt = m_dt * length * length
                base = inertia_dt * speed + mg * ux * length
                pd0 = nkp * e1 + kd * s1
                wn = (base + pd0) / (inertia_dt + kd)
                t1 = pd0 - kd * wn
                hi = ts - ts * wn / wnl
                if t1 > hi:
                    wn = (base + ts) / (inertia_dt + ts_wnl)
                    t1 = ts - ts * wn / wnl
                elif t1 < hi - ts2:
                    wn = (base - ts) / (inertia_dt + ts_wnl)
                    t1 = -ts - ts * wn / wnl
                pw = t1 * speed + t1 * t1 * rloss
                if pw > 0.0:
                    energy += pw
                ft = t1 / length
                f0x = fs * ux + ft * uy
                f0y = fs * uy - ft * ux
                uvn = (ux * avx + uy * avy + (ux * f0x + uy * f0y) / m_dt - dtg * uy
                       + a * uvb) / a1
                fd = nmu * (uvn - uvb)
                l1x = f0x + fd * ux
                l1y = f0y + fd * uy
                g1x = g1y = 0.0
                if ay < 0.0 and avy > 0.0:  # soil
                    g1y = -vis1 * avy
            else:
                hi = ts - ts * speed / wnl
                lo = hi - ts2
                t1 = nkp * e1 - kd * (speed - s1)
                if t1 > hi:
                    t1 = hi
                elif t1 < lo:
                    t1 = lo
                pw = t1 * speed + t1 * t1 * rloss
                if pw > 0.0:
                    energy += pw
                ft = t1 / length
                f0x = fs * ux + ft * uy
                f0y = fs * uy - ft * ux
                if ay < min_fy:
                    min_fy = ay
                if sl1:  # slip
                    hx1 = ax
                mug = mug1
                muc = muc1  # slip
                vxn = (hx1 - ax) / dt
                muy = mu * uy
                cross = muy * ux * vxn
                den = m_dt + muy * uy
                rest = m_dt * avy - mg + f0y + muy * uvb
                spring = -kg1 * (ay - h1)
                vyn = (rest - cross + spring) / (den + mug)
                g1y = spring - mug * vyn
                if g1y < 0.0:
                    mug = spring = g1y = 0.0
                    vyn = (rest - cross) / den
                yd1 = False  # soil
                if g1y > fb1 - kh1 * h1:  # soil
                    yd1 = True
                    hn = (fb1 + kg1 * ay) / (kg1 + kh1)
                    if hn < h1:
                        h1 = hn
                    spring = fb1 - kh1 * h1
                    mug = vis1
                    vyn = (rest - cross + spring) / (den + mug)
                    g1y = spring - mug * vyn
                fd = nmu * (ux * vxn + uy * vyn - uvb)
                l1x = f0x + fd * ux
                l1y = f0y + fd * uy
                g1x = m_dt * (vxn - avx) - l1x
                sl1 = False  # slip
                hold = muc * g1y - kx1 * h1  # slip
                if muc < inf and abs(g1x) > hold:  # slip
                    sl1 = True
                    g1x = copysign(hold, g1x)
                    a00 = m_dt + mu * ux * ux + vis1
                    a01 = mu * ux * uy
                    a11 = den + mug
                    b0 = m_dt * avx + f0x + mu * ux * uvb + g1x
                    b1 = rest + spring
                    det = a00 * a11 - a01 * a01
                    vxn = (b0 * a11 - a01 * b1) / det
                    vyn = (a00 * b1 - a01 * b0) / det
                    g1x = g1x - vis1 * vxn
                    g1y = spring - mug * vyn
                    if g1y < 0.0:
                        g1y = 0.0
                    fd = nmu * (ux * vxn + uy * vyn - uvb)
                    l1x = f0x + fd * ux
                    l1y = f0y + fd * uy
                    hx1 = ax
            # ---------------- leg 2 ----------------
            if cy < h2 and not in2:  # touchdown, located within the substep
                in2 = True
                q = (cy - h2) / (cvy * dt) if cvy < 0.0 else 0.0
                if q > 1.0:
                    q = 1.0
                hx2 = cx - q * cvx * dt
                cvx = cvx - q * cvx
                vc[2] = cvx
                cx = hx2
                kg2, mug2, muc2, fb2, kh2, kx2, vis2 = track_lookup(hx2)
                if sw2:
                    td2 += 1
                    sw2 = False
            rx = cx - bx
            ry = cy - by
            wx = cvx - bvx
            wy = cvy - bvy
            length = sqrt(rx * rx + ry * ry)
            ux = rx / length
            uy = ry / length
            speed = (uy * wx - ux * wy) / length
            e2 = atan2(-rx, -ry) - r2
            if e2 >= PI:
                e2 -= TWO_PI
            elif e2 < -PI:
                e2 += TWO_PI
            fs = nk * (length - l0)
            uvb = ux * bvx + uy * bvy
            if cy >= h2:
                in2 = False
                sl2 = False  # slip
                yd2 = False  # soil
                if cy > clearance:
                    sw2 = True
                    h2 = 0.0
                inertia_dt = m_dt * length * length
                base = inertia_dt * speed + mg * ux * length
                pd0 = nkp * e2 + kd * s2
                wn = (base + pd0) / (inertia_dt + kd)
                t2 = pd0 - kd * wn
                hi = ts - ts * wn / wnl
                if t2 > hi:
                    wn = (base + ts) / (inertia_dt + ts_wnl)
                    t2 = ts - ts * wn / wnl
                elif t2 < hi - ts2:
                    wn = (base - ts) / (inertia_dt + ts_wnl)
                    t2 = -ts - ts * wn / wnl
                pw = t2 * speed + t2 * t2 * rloss
                if pw > 0.0:
                    energy += pw
                ft = t2 / length
                f0x = fs * ux + ft * uy
                f0y = fs * uy - ft * ux
                uvn = (ux * cvx + uy * cvy + (ux * f0x + uy * f0y) / m_dt - dtg * uy
                       + a * uvb) / a1
                fd = nmu * (uvn - uvb)
                l2x = f0x + fd * ux
                l2y = f0y + fd * uy
                g2x = g2y = 0.0
                if cy < 0.0 and cvy > 0.0:  # soil
                    g2y = -vis2 * cvy
            else:
                hi = ts - ts * speed / wnl
                lo = hi - ts2
                t2 = nkp * e2 - kd * (speed - s2)
                if t2 > hi:
                    t2 = hi
                elif t2 < lo:
                    t2 = lo
                pw = t2 * speed + t2 * t2 * rloss
                if pw > 0.0:
                    energy += pw
                ft = t2 / length
                f0x = fs * ux + ft * uy
                f0y = fs * uy - ft * ux
                if cy < min_fy:
                    min_fy = cy
                if sl2:  # slip
                    hx2 = cx
                mug = mug2
                muc = muc2  # slip
                vxn = (hx2 - cx) / dt
                muy = mu * uy
                cross = muy * ux * vxn
                den = m_dt + muy * uy
                rest = m_dt * cvy - mg + f0y + muy * uvb
                spring = -kg2 * (cy - h2)
                vyn = (rest - cross + spring) / (den + mug)
                g2y = spring - mug * vyn
                if g2y < 0.0:
                    mug = spring = g2y = 0.0
                    vyn = (rest - cross) / den
                yd2 = False  # soil
                if g2y > fb2 - kh2 * h2:  # soil
                    yd2 = True
                    hn = (fb2 + kg2 * cy) / (kg2 + kh2)
                    if hn < h2:
                        h2 = hn
                    spring = fb2 - kh2 * h2
                    mug = vis2
                    vyn = (rest - cross + spring) / (den + mug)
                    g2y = spring - mug * vyn
                fd = nmu * (ux * vxn + uy * vyn - uvb)
                l2x = f0x + fd * ux
                l2y = f0y + fd * uy
                g2x = m_dt * (vxn - cvx) - l2x
                sl2 = False  # slip
                hold = muc * g2y - kx2 * h2  # slip
                if muc < inf and abs(g2x) > hold:  # slip
                    sl2 = True
                    g2x = copysign(hold, g2x)
                    a00 = m_dt + mu * ux * ux + vis2
                    a01 = mu * ux * uy
                    a11 = den + mug
                    b0 = m_dt * cvx + f0x + mu * ux * uvb + g2x
                    b1 = rest + spring
                    det = a00 * a11 - a01 * a01
                    vxn = (b0 * a11 - a01 * b1) / det
                    vyn = (a00 * b1 - a01 * b0) / det
                    g2x = g2x - vis2 * vxn
                    g2y = spring - mug * vyn
                    if g2y < 0.0:
                        g2y = 0.0
                    fd = nmu * (ux * vxn + uy * vyn - uvb)
                    l2x = f0x + fd * ux
                    l2y = f0y + fd * uy
                    hx2 = cx
            if sl1 or sl2:  # slip
                slips += 1
            # ---------------- write forces, step ----------------
            fb[0] = -l1x + -l2x
            fb[1] = -l1y + -l2y
            fa[0] = l1x + g1x
            fa[1] = l1y + g1y
            fc[0] = l2x + g2x
            fc[1] = l2y + g2y
            if by < belly and belly_lookup(bx):  # soil
                pen = kb * (belly - by) - cb * bvy
                if pen > 0.0:
                    bellies += 1
                    stop = mb_dt * abs(bvx)
                    drag = mub * pen
                    if drag > stop:
                        drag = stop
                    fb[0] = fb[0] + -copysign(drag, bvx)
                    fb[1] = fb[1] + pen
            cp_step(sp, dt)
            if rec:
                append((e1, e2, t1, t2))
        else:
            i = n
    except (ZeroDivisionError, OverflowError, ValueError):
        diverged = True
    c1.in_contact, c1.hold_x, c1.stiffness, c1.damping, c1.friction = in1, hx1, kg1, mug1, muc1
    c2.in_contact, c2.hold_x, c2.stiffness, c2.damping, c2.friction = in2, hx2, kg2, mug2, muc2
    c1.touchdowns, c2.touchdowns = td1, td2
    c1.slipping, c2.slipping = sl1, sl2
    c1.swung, c2.swung = sw1, sw2
    (c1.bearing, c1.hardening, c1.drag_hardening, c1.viscosity, c1.footprint,
     c1.yielding) = fb1, kh1, kx1, vis1, h1, yd1
    (c2.bearing, c2.hardening, c2.drag_hardening, c2.viscosity, c2.footprint,
     c2.yielding) = fb2, kh2, kx2, vis2, h2, yd2
    return StrideLog(samples, energy * dt, i, fell, diverged, min_fy, slips, bellies, energy)


GROUND_TAGS = ("soil", "slip")  # statements of run_stride tagged "# soil" or "# slip"


def specialise(func, drop: tuple[str, ...], name: str):
    """``func`` recompiled without its statements tagged ``# <tag>`` for a tag in ``drop``.

    Tag the first line of a statement; the statement goes with every following line indented
    deeper (its body, or its continuation lines). Used on Eq. 7 ground only (``Track.
    compliant_only``, and no foot still on other ground): there no foot yields (``# soil``) or
    slips (``# slip``), so those statements compute nothing and dropping them leaves every
    result bit-identical (``tests/test_lean_substep.py``); it saves 1-3% of the substep. The
    generated source is kept as ``func.source``. Returns ``func`` itself if its source cannot
    be read (a build without ``.py`` files).
    """
    try:
        source = textwrap.dedent(inspect.getsource(func))
    except (OSError, TypeError):  # pragma: no cover - no source shipped
        return func
    kept, body_indent = [], None
    for line in source.splitlines(keepends=True):
        indent = len(line) - len(line.lstrip())
        if body_indent is not None:
            if not line.strip() or indent > body_indent:
                continue
            body_indent = None
        if any(line.rstrip().endswith(f"# {tag}") for tag in drop):
            body_indent = indent
            continue
        kept.append(line)
    text = "".join(kept).replace(f"def {func.__name__}(", f"def {name}(", 1)
    filename = f"<rhex_gym._lean_stride.{name}>"
    linecache.cache[filename] = (len(text), None, text.splitlines(keepends=True), filename)
    namespace = func.__globals__  # the module's: names defined later resolve at call time
    exec(compile(text, filename, "exec"), namespace)  # noqa: S102 - our own source, filtered
    out = namespace[name]
    out.source = text
    out.__doc__ = (f"``{func.__name__}`` without its {' and '.join(drop)} statements (for "
                   "tracks of Eq. 7 ground only; bit-identical there).")
    return out


run_stride_compliant = specialise(run_stride, GROUND_TAGS, "run_stride_compliant")


def run_stride_plain(bodies, space, contacts, table, robot, dt: float, track_lookup,
                     fall_height: float, belly_lookup) -> StrideLog:
    """The same stride through pymunk's public API and ``dynamics.leg_step`` (the reference)."""
    body, foot1, foot2 = bodies
    c1, c2 = contacts
    samples = []
    energy = 0.0
    min_fy = math.inf
    slips = bellies = 0
    fell = diverged = False
    i = 0
    n = table.n_substeps
    try:
        for i in range(n):
            pb, vb = body.position + body.velocity * dt, body.velocity
            p1, v1 = foot1.position + foot1.velocity * dt, foot1.velocity
            p2, v2 = foot2.position + foot2.velocity * dt, foot2.velocity
            if pb.y < fall_height:
                fell = True
                break
            outs = []
            for j, (pf, vf, c) in enumerate(((p1, v1, c1), (p2, v2, c2))):
                outs.append(leg_step(tuple(pb), tuple(vb), tuple(pf), tuple(vf),
                                     table.angle[j][i], table.speed[j][i], c, track_lookup,
                                     robot, dt))
                if c.in_contact and pf.y < min_fy:
                    min_fy = pf.y
            o1, o2 = outs
            if o1.foot_vx is not None:
                foot1.velocity = (o1.foot_vx, foot1.velocity.y)
            if o2.foot_vx is not None:
                foot2.velocity = (o2.foot_vx, foot2.velocity.y)
            body.force = (o1.body_force[0] + o2.body_force[0],
                          o1.body_force[1] + o2.body_force[1])
            if pb.y < robot.belly_height and belly_lookup(pb.x):
                bfx, bfy = belly_force(pb.y, vb.x, vb.y, robot, dt)
                if bfy > 0.0:
                    bellies += 1
                    body.force = (body.force.x + bfx, body.force.y + bfy)
            foot1.force = o1.foot_force
            foot2.force = o2.foot_force
            space.step(dt)
            for o in outs:
                if o.power > 0.0:
                    energy += o.power
            if c1.slipping or c2.slipping:
                slips += 1
            if table.record[i]:
                samples.append((o1.angle_error, o2.angle_error, o1.torque, o2.torque))
        else:
            i = n
    except (ZeroDivisionError, OverflowError, ValueError):
        diverged = True
    return StrideLog(samples, energy * dt, i, fell, diverged, min_fy, slips, bellies, energy)
