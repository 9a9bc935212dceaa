"""The Biped RHex as a pymunk space (paper Section III, Fig. 3), stepped one stride at a time.

Only this module and ``_lean_stride.py`` import pymunk. A fresh Space is built for every
episode; bodies are added in a fixed order (body, foot 1, foot 2).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pymunk

from ._lean_stride import BodyViews, StrideLog, run_stride, run_stride_compliant, run_stride_plain
from .dynamics import FootContact, hip_kinematics, max_stable_stiffness
from .gait import ClockTable, Gait, build_clock_table, wrap_angle
from .params import GRAVITY, RobotParams, SimParams
from .track import Track


class StrideTrace(Mapping):
    """Read-only mapping of a stride's channels (``info["stride"]``).

    Not a dict on purpose: Gymnasium's vector envs stack dict-valued info arrays, which fails
    for strides of different gaits (different lengths); a Mapping is kept as one object per env.

    ``block``: None, or ``(StrideBlock, g)`` when the trace is column g of arrays shared by the
    vector env's strides of one gait, for consumers that read many strides at once
    (``wrappers.features``). It is not pickled.
    """

    __slots__ = ("_data", "block")

    def __init__(self, data: dict, block: tuple[StrideBlock, int] | None = None):
        self._data = dict(data)
        self.block = block

    def __getitem__(self, key):
        return self._data[key]

    def __iter__(self):
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __eq__(self, other) -> bool:
        if not isinstance(other, StrideTrace) or set(self._data) != set(other._data):
            return False
        return all(np.array_equal(self._data[k], other._data[k]) for k in self._data)

    __hash__ = None  # mutable arrays inside

    def __repr__(self) -> str:
        return f"StrideTrace({len(self._data['t'])} samples: {', '.join(self._data)})"

    def __getstate__(self):
        return self._data

    def __setstate__(self, state):
        self._data = state
        self.block = None


@dataclass(frozen=True)
class StrideBlock:
    """The channels of G strides of one gait side by side: ``hip_angle``, ``hip_speed``
    (n, 2, G) [rad, rad/s], and the clock's ``ref_angle``, ``ref_speed`` (n, 2) they share;
    ``StrideTrace.block`` names its column."""

    hip_angle: np.ndarray
    hip_speed: np.ndarray
    ref_angle: np.ndarray
    ref_speed: np.ndarray


@dataclass(frozen=True)
class _Part:
    """A part of a stride's clock table, for the lean loop: its rows, and the substep index
    after the last (the loop's n_done when it runs through)."""

    rows: tuple
    n_substeps: int


@dataclass
class SimState:
    """Plain copy of the mechanical state: positions [m] and velocities [m/s] of body and feet."""

    body: np.ndarray  # (4,) x, y, vx, vy
    feet: np.ndarray  # (2, 4)


@dataclass
class StrideRecord:
    """One stride's outcome, as the environment needs it."""

    log: StrideLog
    gait: Gait
    table: ClockTable
    x_start: float
    x_end: float
    touchdowns: tuple[int, int]  # per leg, in this stride
    start_errors: tuple[float, float] = (0.0, 0.0)  # hip angle errors at the starting reset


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


def stride_trace(table: ClockTable, samples: np.ndarray, start_errors, gait: Gait,
                 period: float) -> StrideTrace:
    """info["stride"]: the stride's proprioceptive channels at the trace rate 1 / T.

    Arrays, sample k at t_k = k T, k = 0 .. n - 1, from the stride's clock reset:
    t (n,) [s], phase (n,) in [0, 1), and (n, 2) per leg: hip_angle [rad] (continuous,
    same revolution count as ref_angle), hip_speed [rad/s], ref_angle, ref_speed, torque
    [N m]. Speeds are encoder differences over [t_k, t_k+1] (as a robot measures them;
    the touchdown pin makes the instantaneous speed jump within a substep). torque is
    the command of the substep ending at t_k+1. ``end_angle`` (2,): the hip angles at
    the reset ending the stride. ``gait`` (4,): the clock (t_c, duty, phi_s, phi_0).
    A stride cut short by a fall repeats its last sample; ``n_valid`` counts the real ones.

    ``samples`` (n_valid, 4): (e_1, e_2, tau_1, tau_2) at each sample time after the start;
    ``start_errors``: the hip angle errors at the starting reset; ``period``: T [s].
    """
    n = table.sample_angle.shape[1] - 1
    n_valid = len(samples)
    if n_valid < n:
        pad = samples[-1:] if n_valid else np.array([[*start_errors, 0.0, 0.0]])
        samples = np.concatenate([samples, np.repeat(pad, n - n_valid, 0)])
    errors = np.concatenate([np.asarray(start_errors)[None, :], samples[:, 0:2]])
    ref = table.sample_angle.T  # (n + 1, 2)
    angle = ref + errors
    return StrideTrace({
        "t": np.arange(n) * period,
        "phase": table.phase.copy(),
        "hip_angle": angle[:-1],
        "hip_speed": np.diff(angle, axis=0) / period,
        "ref_angle": ref[:-1].copy(),
        "ref_speed": np.diff(ref, axis=0) / period,
        "torque": samples[:, 2:4].copy(),
        "end_angle": angle[-1].copy(),
        "n_valid": n_valid,
        "gait": gait.as_array().astype(np.float64),
    })


def initial_state(gait: Gait, table: ClockTable, robot: RobotParams, x0: float, rng,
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


class BipedSim:
    """The robot on a track. ``run_stride(gait)`` integrates one clock period."""

    FALL_HEIGHT = 0.05  # body height [m] below which the robot has fallen (l0 = 0.15 m)

    def __init__(self, robot: RobotParams, sim: SimParams, track: Track, gait: Gait,
                 rng: np.random.Generator | None = None, noise_scale: float = 0.0,
                 start_x: float = 0.3):
        self.robot, self.params, self.track = robot, sim, track
        check_stiffness(track, robot, sim)
        self.space = pymunk.Space()
        self.space.gravity = (0.0, -GRAVITY)
        inf = float("inf")
        self.body = pymunk.Body(robot.body_mass, inf)  # pitch locked
        self.feet = (pymunk.Body(robot.foot_mass, inf), pymunk.Body(robot.foot_mass, inf))
        self.space.add(self.body, *self.feet)
        self.contacts = (FootContact(), FootContact())
        self._tables: dict[Gait, ClockTable] = {}
        self._place(gait, start_x, rng, noise_scale)
        self.views = BodyViews((self.body, *self.feet))
        self.time = 0.0  # [s], whole strides
        self.energy = 0.0  # [J], since reset

    # -- set-up ---------------------------------------------------------------------------
    def _place(self, gait: Gait, x0: float, rng, noise_scale: float) -> None:
        body, feet = initial_state(gait, self.clock_table(gait), self.robot, x0, rng,
                                   noise_scale)
        self.body.position, self.body.velocity = body[0:2], body[2:4]
        for foot, f in zip(self.feet, feet, strict=True):
            foot.position, foot.velocity = f[0:2], f[2:4]

    def clock_table(self, gait: Gait) -> ClockTable:
        table = self._tables.get(gait)
        if table is None:
            if len(self._tables) > 256:
                self._tables.clear()
            table = build_clock_table(gait, self.params.dt, self.params.substeps_per_sample)
            self._tables[gait] = table
        return table

    def _ground_at(self, x: float) -> tuple[float, float, float, float, float, float, float]:
        return self.track.segment_at(x).contact_law()

    def _belly_on_soil(self, x: float) -> bool:
        return self.track.penetrable_near(x, self.robot.belly_half_length)

    # -- read-outs --------------------------------------------------------------------------
    def state(self) -> SimState:
        b = self.body
        body = np.array([b.position.x, b.position.y, b.velocity.x, b.velocity.y])
        feet = np.array([[f.position.x, f.position.y, f.velocity.x, f.velocity.y]
                         for f in self.feet])
        return SimState(body, feet)

    def body_x(self) -> float:
        return self.body.position.x

    # -- stepping -------------------------------------------------------------------------------
    def run_stride(self, gait: Gait, plain_api: bool = False, frame_every: int = 0,
                   on_frame=None, first_frame: int = 0) -> StrideRecord:
        """One clock period of ``gait``. ``frame_every`` > 0: call ``on_frame()`` after
        substep ``first_frame`` (default ``frame_every``) and every ``frame_every`` substeps
        after it (rendering at a fixed rate across strides), with a bit-identical result;
        ``self.next_frame`` is then the substep of the next stride that gets the next frame."""
        table = self.clock_table(gait)
        td0 = (self.contacts[0].touchdowns, self.contacts[1].touchdowns)
        x0 = self.body_x()
        bodies = (self.body, *self.feet)
        e0 = tuple(self.reset_sample(gait)[:2])
        args = (self.contacts, table, self.robot, self.params.dt, self._ground_at,
                self.FALL_HEIGHT, self._belly_on_soil)
        if plain_api:
            log = run_stride_plain(bodies, self.space, *args)
        elif frame_every > 0 and self.views.ok:
            log = self._run_in_parts(bodies, table, args, frame_every, on_frame,
                                     first_frame or frame_every)
        else:
            lean = run_stride_compliant if self._compliant_now() else run_stride
            log = lean(bodies, self.space, self.views, *args)
        self.time += log.n_done * self.params.dt
        self.energy += log.energy
        end = [self.body.position, self.body.velocity] + \
            [v for f in self.feet for v in (f.position, f.velocity)]
        if not all(math.isfinite(c) for v in end for c in v):
            log.diverged = True
        x1 = end[0].x if math.isfinite(end[0].x) else x0
        td = (self.contacts[0].touchdowns - td0[0], self.contacts[1].touchdowns - td0[1])
        return StrideRecord(log, gait, table, x0, x1, td, e0)

    def _run_in_parts(self, bodies, table: ClockTable, args, every: int, on_frame,
                      first: int) -> StrideLog:
        """The lean stride in parts ending at substeps first, first + every, ... (then the
        rest), ``on_frame()`` after each but the rest: the same arithmetic in the same order,
        so the same result as in one part."""
        n = table.n_substeps
        ends = list(range(first, n + 1, every))
        self.next_frame = (ends[-1] + every - n) if ends else first - n
        if not ends or ends[-1] < n:
            ends.append(n)
        samples, energy_sum, min_fy, slips, bellies = [], 0.0, math.inf, 0, 0
        log, a = None, 0
        for b in ends:
            part = _Part(table.rows[a:b], b)
            lean = run_stride_compliant if self._compliant_now() else run_stride
            log = lean(bodies, self.space, self.views, args[0], part, *args[2:], energy_sum)
            samples += log.samples
            energy_sum = log.energy_sum
            min_fy = min(min_fy, log.min_foot_height)
            slips += log.slip_substeps
            bellies += log.belly_substeps
            if log.fell or log.diverged:
                break
            if on_frame is not None and (b - first) % every == 0 and b >= first:
                on_frame()
            a = b
        return StrideLog(samples, log.energy, log.n_done, log.fell, log.diverged, min_fy, slips,
                         bellies, energy_sum)

    def _compliant_now(self) -> bool:
        """Eq. 7 ground only, under the feet too (a foot keeps its footprint's ground until it
        lifts off, even if ``track`` was replaced): the loop without soil and slip applies."""
        return self.track.compliant_only and all(
            c.bearing == math.inf and c.friction == math.inf and c.footprint == 0.0
            and not (c.slipping or c.yielding) for c in self.contacts)

    # -- traces -----------------------------------------------------------------------------
    def reset_sample(self, gait: Gait) -> np.ndarray:
        """Poincare sample now (at a clock reset): (e_1, e_2, de_1, de_2) [rad, rad, rad/s,
        rad/s]: angle errors against the clock reference at phase 0 of ``gait``, speed errors
        against the reference rate just before the reset, as in ``poincare_sample``."""
        table = self.clock_table(gait)
        b = self.body
        out = np.zeros(4)
        for j, foot in enumerate(self.feet):
            r = foot.position - b.position
            w = foot.velocity - b.velocity
            try:
                _, _, _, phi, speed = hip_kinematics(r.x, r.y, w.x, w.y)
            except ZeroDivisionError:
                return np.full(4, np.nan)
            out[j] = wrap_angle(phi - float(table.sample_angle[j, 0]))
            out[2 + j] = speed - table.speed[j][-1]
        return out

    def stride_trace(self, rec: StrideRecord) -> StrideTrace:
        """info["stride"] of ``rec`` (see ``stride_trace``)."""
        samples = np.fromiter(itertools.chain.from_iterable(rec.log.samples), np.float64,
                              4 * len(rec.log.samples)).reshape(-1, 4)
        return stride_trace(rec.table, samples, rec.start_errors, rec.gait,
                            self.params.trace_period)

    @staticmethod
    def poincare_sample(stride: Mapping) -> np.ndarray:
        """Proprioceptive Poincare sample at the reset ending the stride:
        (e_1, e_2, de_1, de_2), angle errors at the reset [rad] and speed errors over the last
        sample interval before it [rad/s] (both legs)."""
        e_end = stride["end_angle"] - (stride["ref_angle"][-1] + stride["ref_speed"][-1]
                                       * (stride["t"][1] - stride["t"][0]))
        de_end = stride["hip_speed"][-1] - stride["ref_speed"][-1]
        return np.concatenate([e_end, de_end])

    # -- pickling: the body views hold C pointers; rebuild them ----------------------------
    def __getstate__(self):
        state = self.__dict__.copy()
        del state["views"]
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self.views = BodyViews((self.body, *self.feet))
