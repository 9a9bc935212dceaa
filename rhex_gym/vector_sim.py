"""N robots in one pymunk Space, their forces computed for all at once: the vector env's
simulator.

pymunk integrates; the forces are computed outside it. Every substep reads the positions and
velocities of all 3N bodies (``_body_block.py``), computes ``dynamics.leg_step`` for the 2N legs
and ``dynamics.belly_force`` for the N bodies, writes the forces back and steps the Space once.
The arithmetic is the lean loop's (``_lean_stride.run_stride``), operation for operation, in
one of two substeps:

- ``_substeps_c``: the compiled kernel ``_substep.c`` (``_substep_kernel.py`` builds and loads
  it), a loop over robots with libm's ``atan2``, so each robot follows the single env's
  trajectory bit for bit;
- ``_substeps``: numpy over arrays of robots, the fallback where no C compiler works; numpy's
  ``arctan2`` differs from libm's ``atan2`` in the last bit for a few per cent of arguments,
  so it agrees to about 1e-12 relative on a stable gait (``tests/test_vector_env.py``).

A stride is one clock period per robot, so robots whose gaits have different periods finish at
different substeps. A finished (or fallen) robot's state is saved when it finishes; it keeps
being integrated, untouched by anyone else (no shapes: robots never interact), and its saved
state is written back when the slowest robot finishes. Those idle substeps are not counted as
simulated time.

Bodies are added in the order: N bodies, N first feet, N second feet, so the batch buffer of
(x, y, vx, vy) per body reshapes to (3, N, 4) and the feet's part to legs of shape (2, N).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from . import _substep_kernel
from ._body_block import BodyBlock
from .dynamics import TOUCHDOWN_CLEARANCE
from .gait import ClockArrays, Gait, clock_arrays
from .observation import privileged_values
from .params import GRAVITY, RobotParams, SimParams
from .sim import check_stiffness, initial_state
from .track import Track

PI = math.pi
TWO_PI = 2.0 * math.pi
INF = math.inf
N_LAW = 7  # (k_g, mu_g, mu_c, F_b, k_z, k_x, c), Segment.contact_law()
TERRAIN_FIELDS = ("stiffness", "damping", "friction", "bearing", "hardening", "drag_hardening",
                  "viscosity")  # Segment.ground_info()


class TrackArrays:
    """The tracks of N robots as padded arrays, for vectorised ground look-ups.

    ``ends`` (N, S) segment ends [m] (padded with inf), ``laws`` (N, S, 7) contact laws,
    ``ground`` (N, S, 4) the privileged observation of each segment, ``fields`` (N, S, 7) its
    ``TERRAIN_FIELDS`` (``Segment.ground_info``), ``belly_lo``/``belly_hi``
    (N, S) the open intervals of body x over which the belly is over penetrable ground
    (``Track.penetrable_near``; padding never contains x).
    """

    def __init__(self, n: int, reach: float):
        self.n, self.reach = n, reach  # reach: the belly's half-length [m]
        self.tracks: list[Track | None] = [None] * n
        self._alloc(1)

    def _alloc(self, s: int) -> None:
        n = self.n
        old = getattr(self, "ends", None)
        self.capacity = s
        self.ends = np.full((n, s), INF)
        self.last = np.zeros(n, np.int64)
        self.laws = np.zeros((n, s, N_LAW))
        self.ground = np.zeros((n, s, 4))
        self.fields = np.full((n, s, len(TERRAIN_FIELDS)), np.nan)
        self.length = np.zeros(n)
        self.belly_lo = np.full((n, s), INF)
        self.belly_hi = np.full((n, s), -INF)
        self._cache = (np.full(n, INF), np.full(n, -INF), np.zeros(n, bool))  # (lo, hi, on)
        if old is not None:
            for i, t in enumerate(self.tracks):
                if t is not None:
                    self._fill(i, t)

    def set(self, i: int, track: Track) -> None:
        if self.tracks[i] is track:
            return
        self.tracks[i] = track
        if len(track.segments) > self.capacity:
            self._alloc(max(len(track.segments), 2 * self.capacity))
        else:
            self._fill(i, track)

    def _fill(self, i: int, track: Track) -> None:
        s = len(track.segments)
        self.ends[i] = INF
        self.ends[i, :s] = track.ends
        self.last[i] = s - 1
        self.length[i] = track.length
        self.belly_lo[i], self.belly_hi[i] = INF, -INF
        self._cache[0][i], self._cache[1][i] = INF, -INF
        for k, (seg, lo, hi) in enumerate(zip(track.segments, track.starts, track.ends,
                                              strict=True)):
            self.laws[i, k] = seg.contact_law()
            self.fields[i, k] = list(seg.ground_info().values())
            self.ground[i, k] = privileged_values(seg)
            if seg.penetrable:
                reach = self.reach
                self.belly_lo[i, k] = -INF if k == 0 else lo - reach
                self.belly_hi[i, k] = INF if k == s - 1 else hi + reach

    def segment_index(self, rows: np.ndarray, x: np.ndarray) -> np.ndarray:
        """``Track.segment_index`` of x [m] on the tracks of ``rows``."""
        idx = np.count_nonzero(self.ends[rows] <= x[:, None], axis=1)
        return np.minimum(idx, self.last[rows])

    def at(self, table: np.ndarray, x: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """Rows of ``table`` (one of ``laws``, ``ground``, ``fields``) of the segment under x
        [m] of each robot of ``rows`` (None: every robot); a non-finite x reads the first
        segment."""
        rows = np.arange(self.n) if rows is None else rows
        x = np.where(np.isfinite(x), x, 0.0)
        return table[rows, self.segment_index(rows, x)]

    def belly_on_soil(self, rows: np.ndarray, x: np.ndarray) -> np.ndarray:
        """``Track.penetrable_near(x, belly_half_length)`` on the tracks of ``rows``.

        The answer is constant between two neighbouring interval ends; each robot keeps the
        open stretch around its last query and recomputes only when it has left it."""
        lo, hi, on = self._cache
        inside = (lo[rows] < x) & (x < hi[rows])
        if not inside.all():
            miss, xm = rows[~inside], x[~inside]
            xc = xm[:, None]
            blo, bhi = self.belly_lo[miss], self.belly_hi[miss]
            on[miss] = np.any((blo < xc) & (xc < bhi), axis=1)
            ends = np.concatenate([blo, bhi], axis=1)
            # a non-finite x, or one exactly on an interval end, is not cached
            finite = np.isfinite(xm) & ~(ends == xc).any(axis=1)
            lo[miss] = np.where(finite, np.where(ends < xc, ends, -INF).max(axis=1), INF)
            hi[miss] = np.where(finite, np.where(ends > xc, ends, INF).min(axis=1), -INF)
        return on[rows]


def group_by_gait(gaits: Sequence[Gait | None]) -> dict[Gait | None, np.ndarray]:
    """Robot indices per distinct gait, in order of first appearance."""
    groups: dict[Gait | None, list[int]] = {}
    for i, g in enumerate(gaits):
        groups.setdefault(g, []).append(i)
    return {g: np.array(r) for g, r in groups.items()}


def check_kernel_shapes(arrays: dict[str, np.ndarray], n: int, n_max: int, every: int,
                        n_gaits: int, n_seg: int) -> None:
    """The shapes ``_substep.c`` indexes by (it has no bounds checks of its own)."""
    legs = (2, n)
    want = {"ref_a": (n_max, 2, n_gaits), "ref_s": (n_max, 2, n_gaits),
            "ends": (n, n_seg), "belly_lo": (n, n_seg), "belly_hi": (n, n_seg),
            "laws": (n, n_seg, N_LAW), "samples": (n_max // every, 4, n), "saved": (3, n, 4),
            "landed": (2 * n,), "pv": (3 * n, 4), "force": (3 * n, 2),
            **{k: legs for k in _LEG_FIELDS}}
    for k, v in arrays.items():
        shape = want.get(k, (n,))
        if v.shape != shape:
            raise ValueError(f"substep kernel: {k} must have shape {shape}, got {v.shape}")


@dataclass
class BatchStride:
    """One stride of N robots (arrays over robots unless noted)."""

    n_done: np.ndarray  # substeps simulated (< n_substeps after a fall)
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
    diverged: np.ndarray  # non-finite state at the end


_LEG_FIELDS = ("inc", "hx", "kg", "mug", "muc", "fb", "kh", "kx", "vis", "h", "yd", "sl", "sw",
               "td")


class VectorSim:
    """N robots, each on its own track, stepped one stride at a time."""

    FALL_HEIGHT = 0.05  # as BipedSim

    def __init__(self, n: int, robot: RobotParams, sim: SimParams, substep: str | None = None):
        self.n, self.robot, self.params = n, robot, sim
        # the compiled substep (``_substep.c``), or None for the numpy one
        self.kernel = _substep_kernel.load(substep)
        self.block = BodyBlock([robot.body_mass] * n + [robot.foot_mass] * (2 * n))
        self.tracks = TrackArrays(n, robot.belly_half_length)
        self._tables: dict[Gait, ClockArrays] = {}
        self.time = np.zeros(n)  # [s] simulated since each robot's reset
        # contact state per leg, (2, N); FootContact's defaults
        self.leg = {name: None for name in _LEG_FIELDS}
        self._new_legs()
        self._view = self.block.pv.reshape(3, n, 4)  # (bodies, first feet, second feet)
        self._force = self.block.force.reshape(3, n, 2)

    def _new_legs(self) -> None:
        n = self.n
        defaults = {"inc": False, "hx": 0.0, "kg": 0.0, "mug": 0.0, "muc": INF, "fb": INF,
                    "kh": 0.0, "kx": 0.0, "vis": 0.0, "h": 0.0, "yd": False, "sl": False,
                    "sw": True, "td": 0}
        for name, v in defaults.items():
            dtype = bool if isinstance(v, bool) else (np.int64 if isinstance(v, int) else float)
            self.leg[name] = np.full((2, n), v, dtype)
        self._defaults = defaults

    # -- set-up ---------------------------------------------------------------------------
    def reset_robot(self, i: int, track: Track, gait: Gait, rng, noise_scale: float,
                    start_x: float = 0.3) -> None:
        """Robot i on ``track`` at a fresh start (``sim.initial_state``), contacts cleared."""
        check_stiffness(track, self.robot, self.params)
        self.tracks.set(i, track)
        body, feet = initial_state(gait, self.clock_table(gait), self.robot, start_x, rng,
                                   noise_scale)
        for k, s in enumerate((body, *feet)):
            self.block.set_state(k * self.n + i, *s)
        for name, v in self._defaults.items():
            self.leg[name][:, i] = v
        self.time[i] = 0.0

    def clock_table(self, gait: Gait) -> ClockArrays:
        """The clock of ``gait`` (``gait.clock_arrays``), cached (at most 1024 gaits, about
        70 MB; continuous actions bring a new gait per sub-env and stride)."""
        table = self._tables.get(gait)
        if table is None:
            if len(self._tables) >= 1024:
                self._tables.clear()
            table = clock_arrays(gait, self.params.dt, self.params.substeps_per_sample)
            self._tables[gait] = table
        return table

    # -- read-outs ------------------------------------------------------------------------
    def body_x(self, i: int) -> float:
        """Body x of robot i [m]."""
        self.block.read()
        return float(self._view[0, i, 0])

    def state(self) -> np.ndarray:
        """(3, N, 4): (x, y, vx, vy) [m, m/s] of bodies, first feet, second feet (a copy)."""
        self.block.read()
        return self._view.copy()

    def reset_samples(self, gaits: Sequence[Gait]) -> np.ndarray:
        """(N, 4) Poincare samples now, as ``BipedSim.reset_sample`` (NaN for a leg of zero
        length)."""
        s = self.state()
        rx = s[1:, :, 0] - s[0, :, 0]
        ry = s[1:, :, 1] - s[0, :, 1]
        wx = s[1:, :, 2] - s[0, :, 2]
        wy = s[1:, :, 3] - s[0, :, 3]
        with np.errstate(all="ignore"):
            length = np.sqrt(rx * rx + ry * ry)
            ux = rx / length
            uy = ry / length
            # libm's atan2, as the single env (numpy's arctan2 differs in the last bit)
            phi = np.array([math.atan2(a, b) for a, b in zip((-rx).ravel().tolist(),
                                                             (-ry).ravel().tolist(),
                                                             strict=True)]).reshape(rx.shape)
            speed = (uy * wx - ux * wy) / length
        start = np.empty((2, self.n))
        last_speed = np.empty((2, self.n))
        for g, rows in group_by_gait(gaits).items():
            table = self.clock_table(g)
            start[:, rows] = table.sample_angle[:, 0:1]
            last_speed[:, rows] = table.speed[-1][:, None]
        out = np.empty((self.n, 4))
        out[:, 0:2] = ((phi - start + PI) % TWO_PI - PI).T
        out[:, 2:4] = (speed - last_speed).T
        out[~np.isfinite(length).all(0) | (length == 0).any(0)] = np.nan
        return out

    # -- stepping -----------------------------------------------------------------------
    def run_stride(self, gaits_in: Sequence[Gait | None]) -> BatchStride:
        """One clock period of each robot's gait (robot i plays ``gaits[i]``; None: robot i
        does not move, 0 substeps)."""
        n = self.n
        r = self.robot
        idle_gait = next((g for g in gaits_in if g is not None), Gait(0.6, 0.6, 0.9, 0.0))
        gaits = [idle_gait if g is None else g for g in gaits_in]
        n_sub = np.array([self.clock_table(g).n_substeps for g in gaits])
        n_sub[[i for i, g in enumerate(gaits_in) if g is None]] = 0
        n_max = int(n_sub.max())
        # the clock of each distinct gait, (n_max, 2, G); robot i plays gait column gidx[i]
        groups = group_by_gait(gaits)
        gidx = np.empty(n, np.int64)
        ref_a = np.empty((n_max, 2, len(groups)))
        ref_s = np.empty((n_max, 2, len(groups)))
        for col, (gait, rows) in enumerate(groups.items()):
            gidx[rows] = col
            c = self.clock_table(gait)
            ang, spd = c.angle, c.speed
            k = min(len(ang), n_max)
            ref_a[:k, :, col] = ang[:k]
            ref_s[:k, :, col] = spd[:k]
            if 0 < k < n_max:  # past its stride a robot waits: any finite clock will do
                ref_a[k:, :, col] = ang[k - 1]
                ref_s[k:, :, col] = spd[k - 1]
        every = self.params.substeps_per_sample
        samples = np.empty((n_max // every, 4, n))  # rows past a robot's n_done unused
        start_err = self.reset_samples(gaits)[:, 0:2].T.copy()
        x0 = self.state()[0, :, 0].copy()
        td0 = self.leg["td"].copy()
        if self.kernel is not None:
            out = self._substeps_c(n_sub, n_max, ref_a, ref_s, gidx, samples, every, r)
        else:
            with np.errstate(all="ignore"):
                out = self._substeps(n_sub, n_max, ref_a, ref_s, gidx, samples, every, r)
        energy, fell, min_fy, slips, bellies = out
        end = self.state()
        diverged = ~np.isfinite(end).all(axis=(0, 2))
        n_done = self._n_done
        self.time += n_done * self.params.dt
        x1 = np.where(np.isfinite(end[0, :, 0]), end[0, :, 0], x0)
        return BatchStride(n_done, n_sub, energy * self.params.dt, fell, min_fy, slips, bellies,
                           samples, x0, x1, self.leg["td"] - td0, start_err, diverged)

    def constants(self, r: RobotParams) -> dict[str, float]:
        """The substep's constants, as the lean loop computes them (``(-kp) * e`` is what
        ``-kp * e`` computes)."""
        dt = self.params.dt
        m, mu, ts = r.foot_mass, r.leg_damping, r.stall_torque
        return {"dt": dt, "mu": mu, "nkp": -r.hip_kp, "nk": -r.leg_stiffness, "nmu": -mu,
                "l0": r.leg_rest_length, "kd": r.hip_kd, "ts": ts, "ts2": 2.0 * ts,
                "ts_wnl": ts / r.no_load_speed, "wnl": r.no_load_speed,
                "rloss": r.winding_loss_coefficient, "m_dt": m / dt, "a": mu * dt / m,
                "a1": 1.0 + mu * dt / m, "dtg": dt * GRAVITY, "mg": m * GRAVITY,
                "belly": r.belly_height, "kb": r.belly_stiffness, "cb": r.belly_damping,
                "mub": r.belly_friction, "mb_dt": r.body_mass / dt,
                "fall_height": self.FALL_HEIGHT, "clearance": TOUCHDOWN_CLEARANCE}

    def _substeps_c(self, n_sub, n_max, ref_a, ref_s, gidx, samples, every, r):
        """The substep loop with the compiled kernel (``_substep.c``): the lean loop's
        arithmetic per robot, and pymunk steps the Space between its calls."""
        n = self.n
        dt = self.params.dt
        block, tracks = self.block, self.tracks
        energy = np.zeros(n)
        min_fy = np.full(n, INF)
        slips = np.zeros(n, np.int64)
        bellies = np.zeros(n, np.int64)
        fell = np.zeros(n, bool)
        n_done = n_sub.astype(np.int64)
        saved_state = np.empty((3, n, 4))
        active = np.ones(n, bool)
        landed = np.empty(2 * n, np.int64)
        ref_a, ref_s = np.ascontiguousarray(ref_a), np.ascontiguousarray(ref_s)
        gidx = np.ascontiguousarray(gidx, np.int64)
        arrays = {"ref_a": ref_a, "ref_s": ref_s, "gidx": gidx, "n_sub": n_done.copy(),
                  "ends": tracks.ends, "laws": tracks.laws, "belly_lo": tracks.belly_lo,
                  "belly_hi": tracks.belly_hi, "last": tracks.last,
                  "active": active, "fell": fell, "n_done": n_done, "slips": slips,
                  "bellies": bellies, "energy": energy, "min_fy": min_fy,
                  "saved": saved_state, "samples": samples, "landed": landed}
        arrays.update(self.leg)
        scalars = self.constants(r) | {"n": n, "every": every, "n_gaits": ref_a.shape[2],
                                       "n_seg": tracks.capacity, "n_active": n}
        bodies = {"pv": block.pv, "force": block.force}
        check_kernel_shapes(arrays | bodies, n, n_max, every, ref_a.shape[2], tracks.capacity)
        batch = self.kernel.batch(scalars, arrays, bodies)
        substep, read, write_force, step = self.kernel.substep, block.read, block.write_force, \
            block.step
        set_pv = block.mode == "batch"  # a copy of pymunk's state: touchdowns go through pymunk
        pv = block.pv
        for i in range(n_max):
            read()
            k = substep(batch, i)
            if k and set_pv:
                for body in landed[:k].tolist():
                    block.set_vx(body, float(pv[body, 2]))
            if not batch.n_active:
                break
            write_force()
            step(dt)
        idle = ~active  # robots that finished early: back to their state at their end
        if idle.any():
            rows = np.flatnonzero(idle)
            state = saved_state[:, rows].reshape(3 * len(rows), 4)
            block.set_states((np.arange(3)[:, None] * n + rows).reshape(-1), state)
        self._n_done = n_done
        return energy, fell, min_fy, slips, bellies

    def _substeps(self, n_sub, n_max, ref_a, ref_s, gidx, samples, every, r):
        """The substep loop: ``_lean_stride.run_stride`` over arrays (legs (2, N))."""
        n = self.n
        c = self.constants(r)
        dt, m_dt, a, a1, dtg, mg = c["dt"], c["m_dt"], c["a"], c["a1"], c["dtg"], c["mg"]
        mu, nkp, nk, nmu, l0, kd = c["mu"], c["nkp"], c["nk"], c["nmu"], c["l0"], c["kd"]
        ts, ts2, ts_wnl, wnl, rloss = c["ts"], c["ts2"], c["ts_wnl"], c["wnl"], c["rloss"]
        belly, kb, cb, mub, mb_dt = c["belly"], c["kb"], c["cb"], c["mub"], c["mb_dt"]
        fall_height, clearance = c["fall_height"], c["clearance"]
        leg = self.leg
        tracks = self.tracks
        block = self.block
        read, write_force, step, set_vx = block.read, block.write_force, block.step, \
            block.set_vx
        view = self._view
        force = self._force
        src = view.transpose(2, 0, 1)  # (4, 3, N): x, y, vx, vy of bodies / feet 1 / feet 2
        clock = np.stack([ref_a, ref_s, kd * ref_s], axis=1)  # (n_max, 3, 2, G)
        # Per robot (N,): what the stride returns; written when the robot leaves ``act``.
        energy = np.zeros(n)
        min_fy = np.full(n, INF)
        slips = np.zeros(n, np.int64)
        bellies = np.zeros(n, np.int64)
        fell = np.zeros(n, bool)
        n_done = n_sub.copy()
        saved_state = np.empty((3, n, 4))
        idle = np.zeros(n, bool)  # robots that finished before the slowest
        ends_at = {int(k) for k in np.unique(n_sub)}
        # The robots still in their stride, ``act`` (M,), and their working arrays: legs (2, M),
        # robots (M,). A robot that finishes leaves them (``compact``), so a finished robot
        # costs no numpy work while it waits for the others.
        act = np.arange(n)
        work = {k: v.copy() for k, v in leg.items()}
        acc = {"energy": energy.copy(), "min_leg": np.full((2, n), INF),
               "slips": slips.copy(), "bellies": bellies.copy()}

        def write_back(rows_local: np.ndarray) -> None:
            """The working state of these local robots into the per-robot arrays."""
            g = act[rows_local]
            for k, v in work.items():
                leg[k][:, g] = v[:, rows_local]
            energy[g] = acc["energy"][rows_local]
            min_fy[g] = acc["min_leg"][:, rows_local].min(axis=0)
            slips[g] = acc["slips"][rows_local]
            bellies[g] = acc["bellies"][rows_local]

        def buffers(m_act: int):
            state = np.empty((4, 3, m_act))
            return (state, np.empty((2, 3, m_act)), np.empty((2, 2, m_act)),
                    np.empty((2, 2, m_act)), np.empty((2, 2, m_act)), np.empty((2, 2, m_act)),
                    np.empty((2, 2, m_act)), np.empty((3, m_act, 2)), state[2:4, 0:1],
                    state[2:4, 1:], np.arange(m_act), np.empty((2, 2, m_act)),
                    np.empty((2, 2, m_act)), tuple(np.empty((2, m_act)) for _ in range(28)),
                    tuple(np.empty((2, m_act), bool) for _ in range(6)))

        (state, pred, rel, wrel, unit, f0, leg_force, fw, body_v, foot_v,
         local_rows, pair, pair2, scratch, flags) = buffers(n)
        full = True  # act is every robot
        inc, hx, kg, mug_l, muc_l, fb, kh, kx, vis, h, yd, sl, sw, td = work.values()
        energy_w, min_leg, slips_w, bellies_w = acc.values()
        n_sub_w, gidx_w = n_sub, gidx
        one_gait = ref_a.shape[2] == 1  # (2, 1) clock rows broadcast over the robots
        clock_w = np.empty((3, 2, n))  # this substep's clock of each working robot
        neg_kg = -kg
        any_vis = bool((vis > 0.0).any())
        slippery = muc_l < INF  # legs whose foothold can slip (changes at touchdown only)
        count = np.count_nonzero

        def nonzero(mask: np.ndarray) -> np.ndarray:
            return mask.ravel().nonzero()[0]

        def load(full: bool, state: np.ndarray, pred: np.ndarray):
            """The working robots' state, and their positions predicted as pymunk's position
            update will give them: (bx, by, fx, fy, bvx, bvy, fvx, fvy) (views)."""
            if full:
                np.copyto(state, src)
            else:
                np.take(src, act, axis=2, out=state)
            np.multiply(state[2:4], dt, out=pred)
            np.add(state[0:2], pred, out=pred)
            return (pred[0, 0], pred[1, 0], pred[0, 1:], pred[1, 1:], state[2, 0], state[3, 0],
                    state[2, 1:], state[3, 1:])

        for i in range(n_max):
            read()
            bx, by, fx, fy, bvx, bvy, fvx, fvy = load(full, state, pred)
            down = by < fall_height
            if i in ends_at or count(down):
                done = (n_sub_w == i) | down
                if count(done):  # these robots' strides end (or they fell): they leave act
                    g = act[done]
                    fell[g] = down[done] & (n_sub_w[done] != i)
                    n_done[g] = i
                    saved_state[:, g] = view[:, g]
                    write_back(np.flatnonzero(done))
                    force[:, g] = 0.0  # left to fall freely; their state is restored at the end
                    idle[g] = True
                    keep = ~done
                    act = act[keep]
                    if not len(act):
                        break
                    full = False
                    for k in work:
                        work[k] = work[k][:, keep]
                    for k in acc:
                        acc[k] = acc[k][..., keep]
                    inc, hx, kg, mug_l, muc_l, fb, kh, kx, vis, h, yd, sl, sw, td = \
                        work.values()
                    energy_w, min_leg, slips_w, bellies_w = acc.values()
                    n_sub_w, gidx_w = n_sub_w[keep], gidx_w[keep]
                    neg_kg = -kg
                    any_vis = bool((vis > 0.0).any())
                    (state, pred, rel, wrel, unit, f0, leg_force, fw, body_v, foot_v,
                     local_rows, pair, pair2, scratch, flags) = buffers(len(act))
                    slippery = muc_l < INF
                    clock_w = np.empty((3, 2, len(act)))
                    bx, by, fx, fy, bvx, bvy, fvx, fvy = load(False, state, pred)
            if one_gait:
                r_a, r_s, r_kd = clock[i]  # (2, 1) each, broadcast
            else:
                np.take(clock[i], gidx_w, axis=2, out=clock_w)
                r_a, r_s, r_kd = clock_w
            # ---------------- touchdown, located within the substep ----------------
            land = fy < h
            land &= ~inc
            if count(land):
                j_idx, r_idx = np.nonzero(land)
                q = np.where(fvy[land] < 0.0, (fy[land] - h[land]) / (fvy[land] * dt), 0.0)
                q = np.minimum(q, 1.0)
                hxn = fx[land] - q * fvx[land] * dt
                vx_td = fvx[land] - q * fvx[land]
                inc[land] = True
                hx[land] = hxn
                fvx[land] = vx_td
                fx[land] = hxn
                r_idx = act[r_idx]
                law = tracks.laws[r_idx, tracks.segment_index(r_idx, hxn)]
                kg[land], mug_l[land], muc_l[land] = law[:, 0], law[:, 1], law[:, 2]
                fb[land], kh[land], kx[land], vis[land] = law[:, 3], law[:, 4], law[:, 5], \
                    law[:, 6]
                np.negative(kg, out=neg_kg)
                any_vis = bool((vis > 0.0).any())
                np.less(muc_l, INF, out=slippery)
                swung = land & sw
                td += swung
                sw &= ~swung
                for j, ri, vx in zip(j_idx.tolist(), r_idx.tolist(), vx_td.tolist(),
                                     strict=True):
                    set_vx((j + 1) * n + ri, vx)
            # Below, every array op writes into a buffer of ``scratch`` (out=): the same
            # arithmetic as the lean loop, operation for operation (the formula of each line
            # group is in its comment), with a working set that stays in the cache.
            # ---------------- kinematics ----------------
            (length, speed, e, fs, uvb, inertia_dt, base, pd0, wn, tq, hi, tq_st, pw, ft, uvn,
             fd_air, vxn, muy, cross, den, rest, spring, vyn, gy, fd, gx, hold, t1) = scratch
            air, stance, up, sat, slide, bt = flags
            np.subtract(pred[:, 1:], pred[:, 0:1], out=rel)  # r = foot - hip
            np.subtract(foot_v, body_v, out=wrel)  # w = dr/dt
            np.multiply(rel, rel, out=pair)
            np.add(pair[0], pair[1], out=length)
            np.sqrt(length, out=length)  # l = sqrt(r_x r_x + r_y r_y)
            np.divide(rel, length, out=unit)  # u = r / l
            ux, uy = unit[0], unit[1]
            np.multiply(unit[::-1], wrel, out=pair)
            np.subtract(pair[0], pair[1], out=speed)
            speed /= length  # dphi = (u_y w_x - u_x w_y) / l
            np.negative(rel, out=pair)
            np.arctan2(pair[0], pair[1], out=e)
            e -= r_a  # e = atan2(-r_x, -r_y) - phi_ref, wrapped to [-pi, pi)
            np.greater_equal(e, PI, out=bt)
            np.multiply(bt, TWO_PI, out=t1)
            e -= t1
            np.less(e, -PI, out=bt)
            np.multiply(bt, TWO_PI, out=t1)
            e += t1
            np.subtract(length, l0, out=fs)
            fs *= nk  # f_s = -k (l - l0)
            np.multiply(unit, body_v, out=pair)
            np.add(pair[0], pair[1], out=uvb)  # u . v_body
            np.greater_equal(fy, h, out=air)
            np.logical_not(air, out=stance)
            # ---------------- swing: implicit PD and back-EMF on the hip speed ----------------
            np.multiply(length, m_dt, out=inertia_dt)
            inertia_dt *= length  # m l^2 / dt
            np.multiply(inertia_dt, speed, out=base)
            np.multiply(ux, mg, out=t1)
            t1 *= length
            base += t1  # m l^2 w / dt + m g u_x l
            np.multiply(e, nkp, out=pd0)
            pd0 += r_kd  # -Kp e + Kd dphi_ref
            np.add(base, pd0, out=wn)
            np.add(inertia_dt, kd, out=t1)
            wn /= t1  # new hip speed, PD unclipped
            np.multiply(wn, kd, out=t1)
            np.subtract(pd0, t1, out=tq)
            np.multiply(wn, ts, out=hi)
            hi /= wnl
            np.subtract(ts, hi, out=hi)  # tau_stall (1 - wn / w_nl)
            np.greater(tq, hi, out=up)
            np.subtract(hi, ts2, out=t1)
            np.less(tq, t1, out=sat)
            sat |= up  # the elif of the lean loop: tq > hi excludes tq < hi - 2 tau_stall
            if count(sat):
                t_sat = np.where(up, ts, -ts)
                w_sat = (base + t_sat) / (inertia_dt + ts_wnl)
                np.copyto(tq, t_sat - ts * w_sat / wnl, where=sat)
            # ---------------- stance: PD on the measured speed, clipped ----------------
            np.multiply(speed, ts, out=hi)
            hi /= wnl
            np.subtract(ts, hi, out=hi)
            np.subtract(speed, r_s, out=tq_st)
            tq_st *= kd
            np.multiply(e, nkp, out=t1)
            np.subtract(t1, tq_st, out=tq_st)  # -Kp e - Kd (dphi - dphi_ref)
            np.subtract(hi, ts2, out=t1)
            np.maximum(tq_st, t1, out=tq_st)
            np.minimum(tq_st, hi, out=tq_st)  # within the motor's envelope
            np.copyto(tq, tq_st, where=stance)
            np.multiply(tq, speed, out=pw)
            np.multiply(tq, tq, out=t1)
            t1 *= rloss
            pw += t1
            np.maximum(pw, 0.0, out=pw)  # electrical power, only drawn
            energy_w += pw[0]
            energy_w += pw[1]
            np.divide(tq, length, out=ft)
            np.multiply(unit, fs, out=pair)
            np.multiply(unit, ft, out=pair2)
            np.add(pair[0], pair2[1], out=f0[0])  # f_s u + (tau / l) u_perp
            np.subtract(pair[1], pair2[0], out=f0[1])
            f0y = f0[1]
            # swing leg: implicit damping along the leg
            np.multiply(unit, foot_v, out=pair)
            np.multiply(unit, f0, out=pair2)
            np.add(pair[0], pair[1], out=uvn)
            np.add(pair2[0], pair2[1], out=t1)
            t1 /= m_dt
            uvn += t1
            np.multiply(uy, dtg, out=t1)
            uvn -= t1
            np.multiply(uvb, a, out=t1)
            uvn += t1
            uvn /= a1  # (u.v_f + u.f0 dt / m - g dt u_y + a u.v_b) / (1 + a)
            np.subtract(uvn, uvb, out=fd_air)
            fd_air *= nmu
            # ---------------- stance: pinned at the foothold, vertical velocity implicit -----
            np.minimum(min_leg, fy, out=min_leg, where=stance)
            np.logical_and(stance, sl, out=bt)
            if count(bt):  # re-stick where the foot is
                np.copyto(hx, fx, where=bt)
            np.subtract(hx, fx, out=vxn)
            vxn /= dt
            np.multiply(uy, mu, out=muy)
            np.multiply(muy, ux, out=cross)
            cross *= vxn
            np.multiply(muy, uy, out=den)
            den += m_dt
            np.multiply(fvy, m_dt, out=rest)
            rest -= mg
            rest += f0y
            np.multiply(muy, uvb, out=t1)
            rest += t1  # m v_y / dt - m g + f0_y + mu u_y u.v_b
            np.subtract(fy, h, out=spring)
            spring *= neg_kg  # -k_g (f_y - h_y)
            mug = mug_l
            np.subtract(rest, cross, out=vyn)
            vyn += spring
            np.add(den, mug, out=t1)
            vyn /= t1
            np.multiply(mug, vyn, out=gy)
            np.subtract(spring, gy, out=gy)  # F_y = spring - mu_g v_y
            # the few legs that pull, yield or slide: computed on their own (flat indices k)
            np.less(gy, 0.0, out=bt)
            bt &= stance
            if count(bt):  # the ground never pulls
                k = nonzero(bt)
                mug = mug.copy()
                for arr in (mug, spring, gy):
                    arr.put(k, 0.0)
                vyn.put(k, (rest.take(k) - cross.take(k)) / den.take(k))
            yielding = gy > fb - kh * h
            yielding &= stance
            if count(yielding):  # soil
                k = nonzero(yielding)
                y_fb, y_kh, y_kg = fb.take(k), kh.take(k), kg.take(k)
                hn = (y_fb + y_kg * fy.take(k)) / (y_kg + y_kh)
                y_h = h.take(k)
                y_h = np.where(hn < y_h, hn, y_h)
                h.put(k, y_h)
                y_spring = y_fb - y_kh * y_h
                y_mug = vis.take(k)
                y_vyn = (rest.take(k) - cross.take(k) + y_spring) / (den.take(k) + y_mug)
                if mug is mug_l:
                    mug = mug.copy()
                spring.put(k, y_spring)
                mug.put(k, y_mug)
                vyn.put(k, y_vyn)
                gy.put(k, y_spring - y_mug * y_vyn)
            np.multiply(ux, vxn, out=fd)
            np.multiply(uy, vyn, out=t1)
            fd += t1
            fd -= uvb
            fd *= nmu  # -mu (u.v_f_new - u.v_b)
            np.copyto(fd, fd_air, where=air)
            np.multiply(unit, fd, out=leg_force)
            leg_force += f0
            lx, ly = leg_force[0], leg_force[1]
            np.subtract(vxn, fvx, out=gx)
            gx *= m_dt
            gx -= lx  # what holds the foot at its foothold
            np.multiply(muc_l, gy, out=hold)
            np.multiply(kx, h, out=t1)
            hold -= t1  # mu_c F_y + k_x d
            np.abs(gx, out=t1)
            np.greater(t1, hold, out=slide)
            slide &= slippery
            slide &= stance
            if count(slide):  # slip: slide at the hold limit, viscous drag implicit
                k = nonzero(slide)
                s_ux, s_uy, s_vis, s_uvb = ux.take(k), uy.take(k), vis.take(k), uvb.take(k)
                s_mug, s_spring, s_f0x = mug.take(k), spring.take(k), f0[0].take(k)
                gxs = np.copysign(hold.take(k), gx.take(k))
                a00 = m_dt + mu * s_ux * s_ux + s_vis
                a01 = mu * s_ux * s_uy
                a11 = den.take(k) + s_mug
                b0 = m_dt * fvx.take(k) + s_f0x + mu * s_ux * s_uvb + gxs
                b1 = rest.take(k) + s_spring
                det = a00 * a11 - a01 * a01
                vxs = (b0 * a11 - a01 * b1) / det
                vys = (a00 * b1 - a01 * b0) / det
                fds = nmu * (s_ux * vxs + s_uy * vys - s_uvb)
                lx.put(k, s_f0x + fds * s_ux)
                ly.put(k, f0y.take(k) + fds * s_uy)
                gx.put(k, gxs - s_vis * vxs)
                gy.put(k, np.maximum(s_spring - s_mug * vys, 0.0))
                hx.put(k, fx.take(k))
            # swing legs: no ground, except suction on a foot rising out of mud
            np.copyto(gx, 0.0, where=air)
            np.copyto(gy, 0.0, where=air)
            if any_vis:  # soil
                suck = air & (fy < 0.0) & (fvy > 0.0)
                if count(suck):
                    k = nonzero(suck)
                    gy.put(k, -vis.take(k) * fvy.take(k))
            # ---------------- contact state ----------------
            np.copyto(inc, stance)
            np.copyto(yd, yielding)
            np.copyto(sl, slide)
            np.greater(fy, clearance, out=bt)
            bt &= air
            if count(bt):
                sw |= bt
                np.copyto(h, 0.0, where=bt)
            np.logical_or(slide[0], slide[1], out=bt[0])
            slips_w += bt[0]
            # ---------------- write forces, step ----------------
            neg_l = -leg_force
            np.add(neg_l[0, 0], neg_l[0, 1], out=fw[0, :, 0])
            np.add(neg_l[1, 0], neg_l[1, 1], out=fw[0, :, 1])
            np.add(lx, gx, out=fw[1:, :, 0])
            np.add(ly, gy, out=fw[1:, :, 1])
            low_body = by < belly
            if count(low_body):  # soil
                pen = kb * (belly - by) - cb * bvy
                on = low_body & (pen > 0.0)
                if count(on):
                    on &= tracks.belly_on_soil(act, bx)
                    if count(on):
                        bellies_w += on
                        drag = np.minimum(mub * pen, mb_dt * np.abs(bvx))
                        body_fx, body_fy = fw[0, :, 0], fw[0, :, 1]
                        np.copyto(body_fx, body_fx + -np.copysign(drag, bvx), where=on)
                        np.copyto(body_fy, body_fy + pen, where=on)
            if full:
                np.copyto(force, fw)
            else:
                force[:, act] = fw
            write_force()
            step(dt)
            if (i + 1) % every == 0:
                row = samples[(i + 1) // every - 1]
                if full:
                    row[0:2] = e
                    row[2:4] = tq
                else:
                    row[0:2, act] = e
                    row[2:4, act] = tq
        if len(act):
            write_back(local_rows)
        if idle.any():  # the robots that finished early: back to their state at their end
            rows = np.flatnonzero(idle)
            state = saved_state[:, rows].reshape(3 * len(rows), 4)
            block.set_states((np.arange(3)[:, None] * n + rows).reshape(-1), state)
        self._n_done = n_done
        return energy, fell, min_fy, slips, bellies
