"""Short runs from rest as another robot's joint logs: a development set for ``rhex-logs``
that looks like the hard case of a public data set (``experiments/studies/log_dev_set.py``).

Each run is one robot on one uniform ground for ``duration`` [s], logged at ``rate`` [Hz]:

- the robot (``DEV_ROBOT``) and clock (``DEV_GAIT``) are unlike the env's defaults: 20%
  heavier, legs 25% softer, weaker motors, and a slow clock of 2.4 s, so that a 10 s run holds
  about 4 periods;
- it starts from rest (every velocity zero) at the clock's phase 0, placed at a random height
  and with each foot moved by a random amount (``placement``, [m]): the first stride is a
  transient;
- every parameter of the ground's contact law (``DEV_GROUNDS``) is multiplied by its own
  uniform draw in [1 - perturb, 1 + perturb] per run;
- the log holds the hip angles [rad] and speeds [rad/s] as the encoders give them
  (``sensors.DEFAULT_SENSOR``: noise, quantisation and a zero offset per run), and no clock
  reference, phase or gait column: the matcher sees what a CPG robot's joint log holds.
"""

from __future__ import annotations

import math

import numpy as np

from ..physics.sim import BipedSim
from ..world.gait import Gait
from ..world.params import RobotParams, SimParams
from ..world.sensors import DEFAULT_SENSOR, SensorModel, draw_offsets, measure
from ..world.track import Segment, Track

DEV_ROBOT = RobotParams(body_mass=3.0, leg_stiffness=4500.0, leg_damping=40.0,
                        stall_torque=5.0, no_load_speed=26.0)
DEV_GAIT = Gait(2.4, 0.70, 0.80, 0.05)
# 14 grounds that differ in their contact law (``track.Segment``'s fields), some of them
# close: seven stiffnesses 1.35x apart (Table I's span and beyond), three Coulomb
# frictions, a well damped ground, sand and loose sand (half the grains' resistance), and mud.
# Neighbours 1.35x apart overlap once each run's parameters are perturbed by 10%.
_FIRM = {"stiffness": 30000.0}
DEV_GROUNDS: dict[str, dict[str, float]] = {
    **{f"k{k:.0f}": {"stiffness": k} for k in (30000.0, 22000.0, 16000.0, 12000.0, 9000.0,
                                              6500.0, 5000.0)},
    "ice": {**_FIRM, "friction": 0.15},
    "wet": {**_FIRM, "friction": 0.25},
    "grass": {**_FIRM, "friction": 0.4},
    "damped": {"stiffness": 12000.0, "damping": 600.0},
    "sand": {**_FIRM, "bearing": 0.41, "hardening": 406.4, "drag_hardening": 49.6},
    "loose": {**_FIRM, "bearing": 0.2, "hardening": 203.2, "drag_hardening": 24.8},
    "mud": {**_FIRM, "bearing": 2.98, "hardening": 252.0, "drag_hardening": 30.8,
            "viscosity": 3.61},
}
DEV_ROUGHNESS = 0.3  # each patch's parameters spread +-30% about the run's
CHANNELS = ("hip_angle_1", "hip_angle_2", "hip_speed_1", "hip_speed_2")
TRACK_LENGTH = 4.0  # [m], more than any run walks (1.5 m in 10 s)
PATCH_LENGTH = (0.05, 0.25)  # [m], a foot is 2-5 cm across and a stride 0.3 m long


def _scaled(fields: dict[str, float], spread: float, rng: np.random.Generator
            ) -> dict[str, float]:
    return {k: v * float(rng.uniform(1 - spread, 1 + spread)) for k, v in fields.items()}


def rough_track(name: str, perturb: float, roughness: float, rng: np.random.Generator
                ) -> Track:
    """The ground ``name`` of ``DEV_GROUNDS`` for one run: each of its parameters (and the
    damping) times a uniform draw in [1 - perturb, 1 + perturb]; then laid as patches of
    ``PATCH_LENGTH`` [m], each parameter of each patch times its own draw in
    [1 - roughness, 1 + roughness] (no two footholds alike, as on rough ground)."""
    if name not in DEV_GROUNDS:
        raise ValueError(f"unknown development ground {name!r}; known: {list(DEV_GROUNDS)}")
    for field, v in (("perturb", perturb), ("roughness", roughness)):
        if not (isinstance(v, (int, float)) and 0.0 <= v < 1.0):
            raise ValueError(f"{field} must be in [0, 1), got {v!r}")
    run = _scaled({"damping": Segment(1.0, 1.0).damping, **DEV_GROUNDS[name]}, perturb, rng)
    segments, x = [], 0.0
    while x < TRACK_LENGTH:
        length = float(rng.uniform(*PATCH_LENGTH))
        segments.append(Segment(length, **_scaled(run, roughness, rng)))
        x += length
    return Track(tuple(segments))


def run_log(ground: str, rng: np.random.Generator, perturb: float = 0.1,
            roughness: float = DEV_ROUGHNESS, duration: float = 10.0, rate: float = 10.0,
            placement: float = 0.02,
            robot: RobotParams = DEV_ROBOT, gait: Gait = DEV_GAIT,
            sensor: SensorModel | None = DEFAULT_SENSOR):
    """One run (module docstring) as a ``wrappers.logs.JointLog`` labelled ``ground``."""
    from wrappers.logs.io import JointLog

    params = SimParams()
    sim = BipedSim(robot, params, rough_track(ground, perturb, roughness, rng), gait, rng,
                   noise_scale=placement)
    for b in (sim.body, *sim.feet):  # from rest
        b.velocity = (0.0, 0.0)
    for f in sim.feet:
        f.position = (f.position.x + placement * float(rng.uniform(-1, 1)), f.position.y)
    x0, angles, t_end = sim.body_x(), [], 0.0
    while t_end < duration:
        rec = sim.run_stride(gait)
        trace = sim.stride_trace(rec)
        n = int(trace["n_valid"])
        angles.append(trace["hip_angle"][:n])
        t_end += n * params.trace_period
        if rec.log.fell or rec.log.diverged:
            break
    angle = np.unwrap(np.concatenate(angles), axis=0)  # each stride's trace restarts a turn
    if sensor is not None:
        angle, _ = measure(sensor, angle, params.trace_period, draw_offsets(sensor, rng), rng)
    speed = np.gradient(angle, params.trace_period, axis=0)
    t = np.arange(len(angle)) * params.trace_period
    keep = np.arange(0, len(t), round(1.0 / (rate * params.trace_period)))
    keep = keep[t[keep] < duration]
    x = np.concatenate([angle, speed], axis=1)[keep]
    return JointLog(t[keep], x, CHANNELS, label=ground,
                    source=f"run:{ground}:{int(rng.integers(1 << 30))}",
                    meta={"ground": ground, "perturb": perturb, "fell": bool(rec.log.fell),
                          "distance": sim.body_x() - x0})


def dev_set(per_ground: int, seed: int = 0, perturb: float = 0.1,
            grounds: tuple[str, ...] | None = None, **kwargs) -> list:
    """``per_ground`` runs (``run_log``) of every ground, seeded."""
    if per_ground < 1 or not math.isfinite(per_ground):
        raise ValueError(f"per_ground must be >= 1, got {per_ground!r}")
    rng = np.random.default_rng(seed)
    return [run_log(g, rng, perturb, **kwargs) for g in (grounds or tuple(DEV_GROUNDS))
            for _ in range(per_ground)]
