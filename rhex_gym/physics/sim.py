"""The Biped RHex as a pymunk space (paper Section III, Fig. 3), stepped one stride at a time.

``BipedSim`` is one robot: ``stride_sim.StrideSim`` with N = 1, so the single env and the vector
env run the same code (the stride kernel, or the reference loop). A fresh Space is built for
every episode; bodies are added in a fixed order (body, foot 1, foot 2).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..world.gait import ClockArrays, Gait
from ..world.params import RobotParams, SimParams
from ..world.stride_trace import StrideBlock, StrideTrace  # noqa: F401 (sim's own names)
from ..world.track import Track
from .dynamics import FootContact
from .leg_state import foot_contact
from .stride_sim import StrideSim, check_stiffness, initial_state, nominal_speed  # noqa: F401


@dataclass
class SimState:
    """Plain copy of the mechanical state: positions [m] and velocities [m/s] of body and feet."""

    body: np.ndarray  # (4,) x, y, vx, vy
    feet: np.ndarray  # (2, 4)


@dataclass
class StrideLog:
    """What one stride of one robot gives besides the new pymunk state."""

    samples: np.ndarray  # (n_valid, 4): (e1, e2, tau1, tau2) at each trace sample time
    energy: float  # motor electrical energy, max(P, 0) integrated [J]
    n_done: int  # substeps completed
    fell: bool
    diverged: bool
    min_foot_height: float  # deepest foot position in contact (sink) [m]; inf: no contact
    slip_substeps: int
    belly_substeps: int = 0  # substeps with the belly on penetrable ground


@dataclass
class StrideRecord:
    """One stride's outcome, as the environment needs it."""

    log: StrideLog
    gait: Gait
    table: ClockArrays
    x_start: float
    x_end: float
    touchdowns: tuple[int, int]  # per leg, in this stride
    start_errors: tuple[float, float] = (0.0, 0.0)  # hip angle errors at the starting reset


def stride_trace(table: ClockArrays, samples: np.ndarray, start_errors, gait: Gait,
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
    n = table.sample_ref.shape[0] - 1
    n_valid = len(samples)
    if n_valid < n:
        pad = samples[-1:] if n_valid else np.array([[*start_errors, 0.0, 0.0]])
        samples = np.concatenate([samples, np.repeat(pad, n - n_valid, 0)])
    errors = np.concatenate([np.asarray(start_errors)[None, :], samples[:, 0:2]])
    ref = table.sample_ref  # (n + 1, 2)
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


class BipedSim:
    """The robot on a track. ``run_stride(gait)`` integrates one clock period.

    ``body``, ``feet``: its pymunk bodies (state may be set through them between strides);
    ``engine``: as ``StrideSim`` ("auto", "kernel", "reference").
    """

    FALL_HEIGHT = StrideSim.FALL_HEIGHT

    def __init__(self, robot: RobotParams, sim: SimParams, track: Track, gait: Gait,
                 rng: np.random.Generator | None = None, noise_scale: float = 0.0,
                 start_x: float = 0.3, engine: str | None = None):
        self.robot, self.params = robot, sim
        self.batch = StrideSim(1, robot, sim, engine)
        self.batch.reset_robot(0, track, gait, rng, noise_scale, start_x)
        self._track = track
        self.space = self.batch.space
        self.body, *feet = self.batch.bodies
        self.feet = tuple(feet)
        self.energy = 0.0  # [J], since reset

    @property
    def engine(self) -> str:
        return self.batch.engine

    @property
    def track(self) -> Track:
        return self._track

    @track.setter
    def track(self, track: Track) -> None:
        """A new track from now on (a foot keeps its foothold's ground until it lifts off)."""
        self._track = track
        self.batch.set_track(0, track)

    @property
    def time(self) -> float:
        """Simulated time since reset [s], whole strides (less after a fall)."""
        return float(self.batch.time[0])

    @property
    def contacts(self) -> tuple[FootContact, FootContact]:
        """Each foot's contact state (copies)."""
        leg = self.batch.leg
        return foot_contact(leg, 0, 0), foot_contact(leg, 1, 0)

    @property
    def next_frame(self) -> int:
        return getattr(self.batch, "next_frame", 0)

    def clock_table(self, gait: Gait) -> ClockArrays:
        return self.batch.clock_table(gait)

    # -- read-outs --------------------------------------------------------------------------
    def state(self) -> SimState:
        s = self.batch.state()[:, 0]
        return SimState(s[0].copy(), s[1:].copy())

    def body_x(self) -> float:
        return self.body.position.x

    def footprint_depth(self) -> float:
        """Depth of the deeper footprint in the ground now [m] (0: none)."""
        return -float(self.batch.leg["h"][:, 0].min())

    # -- stepping -------------------------------------------------------------------------------
    def run_stride(self, gait: Gait, frame_every: int = 0, on_frame=None,
                   first_frame: int = 0) -> StrideRecord:
        """One clock period of ``gait``. ``frame_every`` > 0: call ``on_frame()`` after
        substep ``first_frame`` (default ``frame_every``) and every ``frame_every`` substeps
        after it (rendering at a fixed rate across strides), with a bit-identical result;
        ``self.next_frame`` is then the substep of the next stride that gets the next frame."""
        b = self.batch.run_stride([gait], frame_every, on_frame, first_frame)
        n_done = int(b.n_done[0])
        log = StrideLog(b.samples[:n_done // self.params.substeps_per_sample, :, 0],
                        float(b.energy[0]), n_done, bool(b.fell[0]), bool(b.diverged[0]),
                        float(b.min_foot_height[0]), int(b.slip_substeps[0]),
                        int(b.belly_substeps[0]))
        self.energy += log.energy
        return StrideRecord(log, gait, self.clock_table(gait), float(b.x_start[0]),
                            float(b.x_end[0]), (int(b.touchdowns[0, 0]), int(b.touchdowns[1, 0])),
                            (float(b.start_errors[0, 0]), float(b.start_errors[1, 0])))

    # -- traces -----------------------------------------------------------------------------
    def reset_sample(self, gait: Gait) -> np.ndarray:
        """Poincare sample now (at a clock reset): (e_1, e_2, de_1, de_2) [rad, rad, rad/s,
        rad/s]: angle errors against the clock reference at phase 0 of ``gait``, speed errors
        against the reference rate just before the reset, as in ``poincare_sample``."""
        return self.batch.reset_samples([gait])[0]

    def stride_trace(self, rec: StrideRecord) -> StrideTrace:
        """info["stride"] of ``rec`` (see ``stride_trace``)."""
        return stride_trace(rec.table, rec.log.samples, rec.start_errors, rec.gait,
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
