"""N robots in one pymunk Space, stepped one stride at a time: the simulator of both envs (the
single env is N = 1).

pymunk integrates; the forces come from the stride kernel (``_stride.c``, all substeps of a
stride in compiled code) or from the readable reference loop (``reference_loop.py``), which
do the same arithmetic in the same order (``kernel.py`` chooses). Each robot has its own
parameters (``RobotParams``), track and gait.

A stride is one clock period per robot, so robots whose gaits have different periods finish at
different substeps. A finished (or fallen) robot's state is saved when it finishes; it keeps
being integrated, untouched by anyone else (no shapes: robots never interact), and its saved
state is written back when the last robot finishes. Those idle substeps are not simulated time.

Bodies are added in the order: N bodies, N first feet, N second feet.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pymunk

from ..world.gait import ClockArrays, Gait, clock_arrays, wrap_angle
from ..world.params import GRAVITY, RobotParams, SimParams
from ..world.track import Track
from . import kernel, reference_loop
from .dynamics import TOUCHDOWN_CLEARANCE, hip_kinematics, max_stable_stiffness
from .leg_state import LEG_DEFAULTS, new_legs
from .track_arrays import TrackArrays

INF = math.inf
IDLE_GAIT = Gait(0.6, 0.6, 0.9, 0.0)  # the clock an idle robot "plays" (0 substeps of it)
# the kernel's struct fields set for each stride (the others when the sim is made)
PER_STRIDE = ("ref_a", "ref_s", "gidx", "n_sub", "samples", "ends", "laws", "belly_lo",
              "belly_hi", "last")
ROBOT_FIELDS = ("mu", "nkp", "nk", "l0", "kd", "ts", "ts2", "ts_wnl", "wnl", "rloss", "m_dt",
                "a", "a1", "dtg", "mg", "belly", "kb", "cb", "mub", "mb_dt")


def robot_constants(r: RobotParams, dt: float) -> tuple[float, ...]:
    """The kernel's per-robot constants (``ROBOT_FIELDS``), computed as the reference computes
    them (``(-kp) * e`` is what ``-kp * e`` computes)."""
    m, mu, ts = r.foot_mass, r.leg_damping, r.stall_torque
    values = {"mu": mu, "nkp": -r.hip_kp, "nk": -r.leg_stiffness, "l0": r.leg_rest_length,
              "kd": r.hip_kd, "ts": ts, "ts2": 2.0 * ts, "ts_wnl": ts / r.no_load_speed,
              "wnl": r.no_load_speed, "rloss": r.winding_loss_coefficient, "m_dt": m / dt,
              "a": mu * dt / m, "a1": 1.0 + mu * dt / m, "dtg": dt * GRAVITY, "mg": m * GRAVITY,
              "belly": r.belly_height, "kb": r.belly_stiffness, "cb": r.belly_damping,
              "mub": r.belly_friction, "mb_dt": r.body_mass / dt}
    return tuple(values[k] for k in ROBOT_FIELDS)


def lru_lookup(cache: dict, key, size: int, make):
    """``cache[key]``, made by ``make()`` if missing; ``cache`` keeps the ``size`` most recently
    used keys (a dict in use order: the oldest first, dropped first)."""
    value = cache.pop(key, None)  # re-inserted: the newest
    if value is None:
        if len(cache) >= size:
            del cache[next(iter(cache))]
        value = make()
    cache[key] = value
    return value


def group_by_gait(gaits: Sequence[Gait | None]) -> dict[Gait | None, np.ndarray]:
    """Robot indices per distinct gait, in order of first appearance."""
    groups: dict[Gait | None, list[int]] = {}
    for i, g in enumerate(gaits):
        groups.setdefault(g, []).append(i)
    return {g: np.array(r) for g, r in groups.items()}


@dataclass
class StridePlan:
    """What the substeps of one stride read: the clocks ``ref_a``, ``ref_s`` (n_max, 2, G)
    [rad, rad/s] of the G distinct gaits, robot r playing column ``gidx[r]`` for ``n_sub[r]``
    substeps; and where they write the trace samples, ``samples`` (n_max / every, 4, N)."""

    ref_a: np.ndarray
    ref_s: np.ndarray
    gidx: np.ndarray
    n_sub: np.ndarray
    samples: np.ndarray
    every: int


@dataclass
class BatchStride:
    """One stride of N robots (arrays over robots unless noted)."""

    n_done: np.ndarray  # substeps simulated (< n_substeps after a fall or a divergence)
    n_substeps: np.ndarray  # the stride's clock period in substeps
    energy: np.ndarray  # motor electrical energy [J]
    fell: np.ndarray
    min_foot_height: np.ndarray  # [m]; inf: no foot in contact
    slip_substeps: np.ndarray
    belly_substeps: np.ndarray
    samples: np.ndarray  # (n_samples_max, 4, N): (e_1, e_2, tau_1, tau_2) per trace sample
    x_start: np.ndarray  # [m]
    x_end: np.ndarray
    touchdowns: np.ndarray  # (2, N) in this stride
    start_errors: np.ndarray  # (2, N) hip angle errors at the starting reset [rad]
    diverged: np.ndarray  # a division by zero, or a non-finite state at the end


def check_stiffness(track: Track, robot: RobotParams, sim: SimParams) -> None:
    """Raise ValueError for a segment too stiff to integrate at this substep."""
    for i, seg in enumerate(track.segments):
        limit = max_stable_stiffness(seg.damping, robot, sim.dt)
        if seg.stiffness > limit:
            raise ValueError(f"segment {i}: field 'stiffness' = {seg.stiffness!r} N/m exceeds "
                             f"{limit:.4g} N/m, the stable limit at dt = {sim.dt} s with damping "
                             f"{seg.damping} N s/m; raise the damping or lower the substep")
        # suction on a rising foot is explicit: c dt / M_f < 1, with a factor 2 of margin
        visc_limit = 0.5 * robot.foot_mass / sim.dt
        if seg.viscosity > visc_limit:
            raise ValueError(f"segment {i}: field 'viscosity' = {seg.viscosity!r} N s/m exceeds "
                             f"{visc_limit:.4g} N s/m, the stable limit at dt = {sim.dt} s; "
                             "lower the viscosity or the substep")


def nominal_speed(gait: Gait, robot: RobotParams) -> float:
    """Rough forward speed [m/s]: two stances per period, each of chord 2 l0 sin(phi_s / 2)."""
    return 4.0 * robot.leg_rest_length * math.sin(0.5 * gait.sweep) / gait.period


def initial_state(gait: Gait, table: ClockArrays, robot: RobotParams, x0: float, rng,
                  noise_scale: float) -> tuple[tuple[float, ...], list[tuple[float, ...]]]:
    """A favourable start: legs on their clock references at the reset, body moving at the
    gait's nominal speed, feet at rest length or on the surface, whichever is higher.

    Returns (x, y, vx, vy) of the body and of each foot [m, m/s]; draws two uniforms from
    ``rng`` when ``noise_scale`` > 0 (body height [m], speed [m/s]).
    """
    y0 = robot.leg_rest_length * math.cos(0.5 * gait.sweep) * 0.97
    vx0 = nominal_speed(gait, robot)
    if rng is not None and noise_scale > 0:
        y0 += noise_scale * float(rng.uniform(-1, 1))
        vx0 += noise_scale * float(rng.uniform(-1, 1))
    feet = []
    for j in range(2):
        phi = float(table.sample_angle[j, 0])
        fx = x0 - robot.leg_rest_length * math.sin(phi)
        fy = max(0.0, y0 - robot.leg_rest_length * math.cos(phi))
        feet.append((fx, fy, 0.0 if fy == 0.0 else vx0, 0.0))
    return (x0, y0, vx0, 0.0), feet


def check_robot(robot: object, where: str = "robot") -> RobotParams:
    if not isinstance(robot, RobotParams):
        raise TypeError(f"{where} must be a rhex_gym.world.params.RobotParams, got "
                        f"{type(robot).__name__}")
    return robot


class StrideSim:
    """``n`` robots (``robot``: one ``RobotParams`` for all, or one per robot), each on its own
    track; ``run_stride(gaits)`` integrates one clock period of each robot's gait.

    ``engine``: "auto", "kernel" or "reference" (``kernel.py``); ``self.engine`` says which
    runs.
    """

    FALL_HEIGHT = 0.05  # body height [m] below which a robot has fallen (l0 = 0.15 m)
    OUTPUTS = {"active": bool, "fell": bool, "diverged": bool, "n_done": np.int64,
               "slips": np.int64, "bellies": np.int64, "energy": np.float64,
               "min_fy": np.float64}

    def __init__(self, n: int, robot: RobotParams | Sequence[RobotParams], sim: SimParams,
                 engine: str | None = None):
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"StrideSim: n must be an int >= 1, got {n!r}")
        robots = list(robot) if isinstance(robot, (list, tuple)) else [robot] * n
        if len(robots) != n:
            raise ValueError(f"robot: one RobotParams for all or one per robot ({n}), got "
                             f"{len(robots)}")
        for i, r in enumerate(robots):
            check_robot(r, f"robot[{i}]")
        self.n, self.params = int(n), sim
        self.requested_engine = engine  # what was asked for, chosen again when unpickled
        self.module = kernel.choose(engine)
        self.engine = "reference" if self.module is None else "kernel"
        self.space = pymunk.Space()
        self.space.gravity = (0.0, -GRAVITY)
        inf = float("inf")
        self.bodies = [pymunk.Body(r.body_mass, inf) for r in robots]  # pitch locked
        self.bodies += [pymunk.Body(r.foot_mass, inf) for _ in range(2) for r in robots]
        self.space.add(*self.bodies)
        self.robots = robots
        self.constants = np.array([robot_constants(r, sim.dt) for r in robots])
        self.tracks = TrackArrays(n, [r.belly_half_length for r in robots])
        self.leg = new_legs(n)
        self.out = {k: np.zeros(n, t) for k, t in self.OUTPUTS.items()}
        self.saved = np.zeros((3, n, 4))  # each robot's state at its stride's end
        self.time = np.zeros(n)  # [s] simulated since each robot's reset
        self._tables: dict[Gait, ClockArrays] = {}
        self._batch = None
        self._connect()

    # -- the kernel's struct --------------------------------------------------------------
    def _connect(self) -> None:
        """The kernel's struct, on the arrays that live as long as the sim (None: reference)."""
        if self.module is None:
            self._batch = None
            return
        m = self.module
        layout = [name for name, _ in m.ffi.typeof("rhex_robot").fields]
        if layout != list(ROBOT_FIELDS):  # pragma: no cover - _stride.c and this file disagree
            raise RuntimeError(f"stride kernel: rhex_robot's fields {layout} are not "
                               f"ROBOT_FIELDS {list(ROBOT_FIELDS)}")
        batch = m.ffi.new("rhex_batch *")
        self._body_ptrs = kernel.body_pointers(m, self.bodies)
        space, step = kernel.space_handles(m, self.space)
        self._robot_ptr = m.ffi.cast("const rhex_robot *",
                                     self.constants.__array_interface__["data"][0])
        kernel.set_fields(m, batch, {
            "dt": self.params.dt, "fall_height": self.FALL_HEIGHT,
            "clearance": TOUCHDOWN_CLEARANCE, "n": self.n, "every": 1, "n_gaits": 1,
            "n_seg": 1, "robot": self._robot_ptr, "body": self._body_ptrs, "space": space,
            "space_step": step, "saved": self.saved, "n_active": 0, **self.leg, **self.out})
        missing = kernel.missing_fields(m, {
            "dt", "fall_height", "clearance", "n", "every", "n_gaits", "n_seg", "robot", "body",
            "space", "space_step", "saved", "n_active", *self.leg, *self.out, *PER_STRIDE})
        if missing:  # pragma: no cover - _stride.c and this file disagree
            raise RuntimeError(f"stride kernel: fields never set: {missing}")
        self._batch = batch

    def __getstate__(self):
        state = self.__dict__.copy()
        for k in ("_batch", "_body_ptrs", "_robot_ptr", "module"):
            state.pop(k, None)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self.module = kernel.choose(self.requested_engine)
        self.engine = "reference" if self.module is None else "kernel"
        self._connect()

    # -- set-up ---------------------------------------------------------------------------
    def _index(self, i: int) -> int:
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < self.n:
            raise IndexError(f"robot index must be an int in [0, {self.n}), got {i!r}")
        return int(i)

    def set_robot(self, i: int, robot: RobotParams) -> None:
        """Robot i's parameters (its body masses too)."""
        i = self._index(i)
        self.robots[i] = r = check_robot(robot)
        self.constants[i] = robot_constants(r, self.params.dt)
        n = self.n
        self.bodies[i].mass = r.body_mass
        self.bodies[n + i].mass = self.bodies[2 * n + i].mass = r.foot_mass
        self.tracks.set_reach(i, r.belly_half_length)

    def set_track(self, i: int, track: Track) -> None:
        """Robot i's track, from now on (a foot keeps its foothold's ground until it lifts)."""
        self.tracks.set(self._index(i), track)

    def reset_robot(self, i: int, track: Track, gait: Gait, rng, noise_scale: float,
                    start_x: float = 0.3) -> None:
        """Robot i on ``track`` at a fresh start (``initial_state``), contacts cleared."""
        i = self._index(i)
        robot = self.robots[i]
        check_stiffness(track, robot, self.params)
        self.tracks.set(i, track)
        body, feet = initial_state(gait, self.clock_table(gait), robot, start_x, rng,
                                   noise_scale)
        for k, s in enumerate((body, *feet)):
            b = self.bodies[k * self.n + i]
            b.position, b.velocity, b.force = s[0:2], s[2:4], (0.0, 0.0)
        for name, v in LEG_DEFAULTS.items():
            self.leg[name][:, i] = v
        self.time[i] = 0.0

    def clock_table(self, gait: Gait) -> ClockArrays:
        """The clock of ``gait`` (``gait.clock_arrays``), cached for ``clock_cache_size``
        gaits, the least recently used dropped first. Continuous actions bring a new gait per
        robot and stride, which no later stride reuses: a cache that only grows would take
        fresh memory, and its page faults, on every stride."""
        return lru_lookup(self._tables, gait, self.clock_cache_size, lambda: clock_arrays(
            gait, self.params.dt, self.params.substeps_per_sample))

    @property
    def clock_cache_size(self) -> int:
        """Gaits whose clocks are kept: N + 64, so that a stride's clocks (at most N gaits,
        35-90 KB each at 0.5 ms substeps) stay cached from its plan to its observation, and
        a gait library's besides."""
        return self.n + 64

    # -- read-outs ------------------------------------------------------------------------
    def body_x(self, i: int) -> float:
        """Body x of robot i [m]."""
        return self.bodies[i].position.x

    def state(self) -> np.ndarray:
        """(3, N, 4): (x, y, vx, vy) [m, m/s] of bodies, first feet, second feet (a copy)."""
        out = np.empty((3, self.n, 4))
        if self._batch is not None:
            self.module.lib.rhex_read_state(self._batch, kernel.pointer(self.module, "state",
                                                                        out))
        else:
            for k, b in enumerate(self.bodies):
                out.reshape(-1, 4)[k] = (*b.position, *b.velocity)
        return out

    def reset_samples(self, gaits: Sequence[Gait], s: np.ndarray | None = None) -> np.ndarray:
        """(N, 4) Poincare samples now (at a clock reset): (e_1, e_2, de_1, de_2) [rad, rad,
        rad/s, rad/s], angle errors against the clock reference at phase 0 of each robot's
        gait, speed errors against the reference rate just before the reset (a row of NaN for
        a leg of zero length). ``s``: the state, if already read."""
        s = (self.state() if s is None else s).tolist()
        out = np.empty((self.n, 4))
        refs: dict[Gait, tuple] = {}
        for r, g in enumerate(gaits):
            ref = refs.get(g)
            if ref is None:
                t = self.clock_table(g)
                ref = refs[g] = (*t.sample_angle[:, 0].tolist(), *t.speed[-1].tolist())
            bx, by, bvx, bvy = s[0][r]
            try:
                for j in range(2):
                    fx, fy, fvx, fvy = s[1 + j][r]
                    _, _, _, phi, speed = hip_kinematics(fx - bx, fy - by, fvx - bvx, fvy - bvy)
                    out[r, j] = wrap_angle(phi - ref[j])
                    out[r, 2 + j] = speed - ref[2 + j]
            except ZeroDivisionError:
                out[r] = np.nan
        return out

    # -- stepping -------------------------------------------------------------------------
    def plan(self, gaits_in: Sequence[Gait | None]) -> StridePlan:
        """The clocks of a stride (robot i plays ``gaits[i]``; None: it does not move)."""
        n = self.n
        idle_gait = next((g for g in gaits_in if g is not None), IDLE_GAIT)
        gaits = [idle_gait if g is None else g for g in gaits_in]
        n_sub = np.array([self.clock_table(g).n_substeps for g in gaits], np.int64)
        n_sub[[i for i, g in enumerate(gaits_in) if g is None]] = 0
        n_max = int(n_sub.max())
        groups = group_by_gait(gaits)
        gidx = np.empty(n, np.int64)
        every = self.params.substeps_per_sample
        samples = np.empty((n_max // every, 4, n))  # rows past a robot's n_done unused
        if len(groups) == 1:  # one gait: its clock as it is
            c = self.clock_table(gaits[0])
            gidx[:] = 0
            return StridePlan(c.angle.reshape(-1, 2, 1), c.speed.reshape(-1, 2, 1), gidx,
                              n_sub, samples, every)
        ref_a = np.empty((n_max, 2, len(groups)))
        ref_s = np.empty((n_max, 2, len(groups)))
        for col, (gait, rows) in enumerate(groups.items()):
            gidx[rows] = col
            c = self.clock_table(gait)
            k = min(len(c.angle), n_max)
            ref_a[:k, :, col] = c.angle[:k]
            ref_s[:k, :, col] = c.speed[:k]
            if 0 < k < n_max:  # past its stride a robot waits: any finite clock will do
                ref_a[k:, :, col] = c.angle[k - 1]
                ref_s[k:, :, col] = c.speed[k - 1]
        return StridePlan(ref_a, ref_s, gidx, n_sub, samples, every)

    def run_stride(self, gaits: Sequence[Gait | None], frame_every: int = 0, on_frame=None,
                   first_frame: int = 0) -> BatchStride:
        """One clock period of each robot's gait (None: robot i does not move, 0 substeps).

        ``frame_every`` > 0: call ``on_frame()`` after substep ``first_frame`` (default
        ``frame_every``) and every ``frame_every`` substeps after it while a robot is still in
        its stride (rendering at a fixed rate across strides), with a bit-identical result;
        ``self.next_frame`` is then the substep of the next stride that gets the next frame.
        """
        plan = self.plan(gaits)
        s = self.state()
        start_err = self._start_errors(gaits, s)
        x0 = s[0, :, 0].copy()
        td0 = self.leg["td"].copy()
        out = self.out
        out["active"][:] = True
        for k in ("fell", "diverged", "slips", "bellies", "energy"):
            out[k][:] = 0
        out["n_done"][:] = plan.n_sub
        out["min_fy"][:] = INF
        n_max = int(plan.n_sub.max())
        if self._batch is not None:
            kernel.set_fields(self.module, self._batch, {
                "every": plan.every, "n_gaits": plan.ref_a.shape[2], "ref_a": plan.ref_a,
                "ref_s": plan.ref_s, "gidx": plan.gidx, "n_sub": plan.n_sub,
                "samples": plan.samples, "n_active": self.n})
            self._check_shapes(plan, n_max)
            run = self._run_kernel
        else:
            run = self._run_reference
        if frame_every > 0:
            last = self._run_in_parts(run, plan, n_max, frame_every, on_frame,
                                      first_frame or frame_every)
        else:
            last = run(plan, 0, n_max + 1)
        self._put_back(last)
        end = self.saved
        diverged = out["diverged"] | ~np.isfinite(end).all(axis=(0, 2))
        n_done = out["n_done"].copy()
        self.time += n_done * self.params.dt
        x1 = np.where(np.isfinite(end[0, :, 0]), end[0, :, 0], x0)
        return BatchStride(n_done, plan.n_sub, out["energy"] * self.params.dt,
                           out["fell"].copy(), out["min_fy"].copy(), out["slips"].copy(),
                           out["bellies"].copy(), plan.samples, x0, x1.copy(),
                           self.leg["td"] - td0, start_err, diverged)

    def _put_back(self, last: int) -> None:
        """The robots whose stride ended before substep ``last`` (integrated since, untouched):
        back to their saved end state, through pymunk's API (which also updates each body's
        transform, from which pymunk reads its position)."""
        n = self.n
        for r in np.flatnonzero(self.out["n_done"] != last).tolist():
            for k in range(3):
                b, s = self.bodies[k * n + r], self.saved[k, r].tolist()
                b.position, b.velocity = s[0:2], s[2:4]

    def _start_errors(self, gaits: Sequence[Gait | None], s: np.ndarray) -> np.ndarray:
        """(2, N) hip angle errors at the starting reset (an idle robot: any gait's clock)."""
        some = next((g for g in gaits if g is not None), IDLE_GAIT)
        return self.reset_samples([some if g is None else g for g in gaits], s)[:, 0:2].T.copy()

    def _run_kernel(self, plan: StridePlan, i0: int, i1: int) -> int:
        t = self.tracks  # again: an on_frame callback may have given a robot a new track
        kernel.set_fields(self.module, self._batch, {
            "n_seg": t.capacity, "ends": t.ends, "laws": t.laws, "belly_lo": t.belly_lo,
            "belly_hi": t.belly_hi, "last": t.last})
        return self.module.lib.rhex_run(self._batch, i0, i1)

    def _run_reference(self, plan: StridePlan, i0: int, i1: int) -> int:
        return reference_loop.run(self, plan, i0, i1)

    def _check_shapes(self, plan: StridePlan, n_max: int) -> None:
        """The shapes the kernel indexes by (it has no bounds checks of its own)."""
        n, g, s = self.n, plan.ref_a.shape[2], self.tracks.capacity
        want = {"ref_a": (plan.ref_a, (plan.ref_a.shape[0], 2, g)),
                "ref_s": (plan.ref_s, plan.ref_a.shape), "ends": (self.tracks.ends, (n, s)),
                "laws": (self.tracks.laws, (n, s, 7)), "belly_lo": (self.tracks.belly_lo, (n, s)),
                "belly_hi": (self.tracks.belly_hi, (n, s)), "last": (self.tracks.last, (n,)),
                "samples": (plan.samples, (n_max // plan.every, 4, n)),
                "gidx": (plan.gidx, (n,)), "n_sub": (plan.n_sub, (n,)),
                "constants": (self.constants, (n, len(ROBOT_FIELDS)))}
        for k, (arr, shape) in want.items():
            if arr.shape != shape or not arr.flags.c_contiguous:
                raise ValueError(f"stride kernel: {k} must be C-contiguous of shape {shape}, "
                                 f"got {arr.shape}")
        if plan.ref_a.shape[0] < n_max or not 0 <= int(plan.gidx.min()) <= \
                int(plan.gidx.max()) < g:
            raise ValueError("stride kernel: the clocks do not cover every robot's stride")

    def _run_in_parts(self, run, plan: StridePlan, n_max: int, every: int, on_frame,
                      first: int) -> int:
        """The stride in parts ending at substeps first, first + every, ... (then the rest),
        ``on_frame()`` after each but the rest: the same arithmetic in the same order, so the
        same result as in one part."""
        ends = list(range(first, n_max + 1, every))
        self.next_frame = (ends[-1] + every - n_max) if ends else first - n_max
        a = 0
        for b in ends:
            stop = run(plan, a, b)
            if stop < b:  # every robot's stride ended
                return stop
            if on_frame is not None:
                on_frame()
            a = b
        return run(plan, a, n_max + 1)
