"""BipedRHex-v2: the paper's Biped RHex walking over piecewise-ground tracks.

See :class:`BipedRHexEnv` for the reference (spaces, reward, episode end, arguments).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import observation as obs_spec
from .physics import kernel
from .physics.sim import BipedSim, StrideRecord, check_stiffness
from .physics.stride_sim import check_robot
from .stride_outcome import OUTCOME_FIELDS, RewardWeights, stride_outcome
from .world.gait import Gait
from .world.gaits import DEFAULT_GAIT, check_clock_box, gait_from_continuous, library
from .world.grounds import ground_name
from .world.params import GRAVITY, RobotParams, SimParams
from .world.sensors import check_sensor, draw_offsets, measure_reset, measured_trace
from .world.track import TRAIN_TRACK_SEEDS, Track, resolve_track, track_from_seed
from .world.variation import (
    check_variation,
    draw_robot,
    fixed_values,
    robot_info,
    stiffest_case,
    upper_robot,
)

# info at step and at reset: (key, type or shape, unit, meaning); the docstring's tables and
# tests/test_env.py's check of the real keys both come from these.
STEP_INFO = (
    ("stride", "StrideTrace", "-", "the stride's trace at 1 kHz: t (n,) [s], phase (n,) [-, "
     "fraction of the clock period in [0, 1)], and per leg (n, 2) hip_angle [rad], hip_speed "
     "[rad/s], ref_angle [rad], ref_speed [rad/s], torque [N m]; end_angle (2,) [rad], the "
     "hip angles at the reset ending the stride (angles are continuous: 0 is the leg straight "
     "down, growing by 2 pi per revolution as the clock's reference does); n_valid (int), "
     "the samples simulated (n but after a fall); gait (4,) [s, -, rad, rad] "
     "(``sim.stride_trace``)"),
    ("poincare", "(4,)", "rad, rad/s", "Poincare sample at the reset ending the stride "
     "(``POINCARE_COMPONENTS``)"),
    ("terrain", "dict", "N/m, N s/m, -, N, N/m, N/m, N s/m", "true segment under the body "
     "(evaluation only), as the contact law uses it: stiffness, damping, friction (inf: never "
     "slips; 0 on penetrable ground without one), bearing (inf: firm), hardening, "
     "drag_hardening, viscosity"),
    ("ground", "str", "-", "name of that ground in the library (``grounds.GROUNDS``: k30000 ... "
     "k5000, sand, mud, ice), or 'custom' (``grounds.ground_name``; evaluation only)"),
    ("x", "float", "m", "body x at the stride's end"),
    ("gait", "dict", "-, s, -, rad, rad", "index (-1: continuous action), period, duty, "
     "sweep, offset"),
    ("forward_speed", "float", "m/s", "progress over the stride's duration"),
    ("sim_time", "float", "s", "the stride's duration: one clock period, less after a fall"),
    ("energy", "float", "J", "electrical energy of both motors"),
    ("energy_total", "float", "J", "energy plus the idle power over the stride"),
    ("cost_of_transport", "float", "-", "energy_total / (M g dx); inf without progress"),
    ("reward_forward", "float", "-", "forward_reward_weight * dx"),
    ("reward_energy", "float", "-", "-energy_cost_weight * energy_total / (M g)"),
    ("touchdowns", "(2,) int", "-", "landings per leg in the stride"),
    ("max_sink", "float", "m", "deepest foot position in contact"),
    ("slip_fraction", "float", "-", "substeps with a foot sliding"),
    ("fell", "bool", "-", "the body fell (terminated)"),
    ("stalled", "bool", "-", "no progress over stall_time (truncated)"),
    ("max_footprint_depth", "float", "m", "deepest footprint in the ground at the stride's end"),
    ("belly_fraction", "float", "-", "substeps with the belly on penetrable ground"),
    ("body_height", "float", "m", "body height at the stride's end"),
    ("diverged", "bool", "-", "the state became non-finite (terminated; observation zeros)"),
    ("robot", "dict", "SI (RobotParams' units)", "the robot's parameters in force this episode, "
     "under RobotParams' field names (``robot_variation``, ``options['robot']``)"),
)
# with a sensor model only
SENSOR_INFO = (
    ("stride_true", "StrideTrace", "as stride", "the stride's true trace (``stride`` is then "
     "what the encoders measured; for evaluation)"),
)
RESET_INFO = (
    ("x", "float", "m", "body x at the start"),
    ("terrain", "dict", "as at step", "true segment under the body"),
    ("ground", "str", "-", "its library name, or 'custom' (as at step)"),
    ("poincare", "(4,)", "rad, rad/s", "Poincare sample at the starting reset"),
    ("track_length", "float", "m", "where the track ends (truncation)"),
    ("track_seed", "int", "-", "the random preset's track seed (``track.track_from_seed``; "
     "-1: a fixed track)"),
    ("robot", "dict", "as at step", "the robot's parameters in force this episode"),
)


def info_table(rows) -> str:
    """A markdown table of info keys (the docstring's)."""
    lines = ["| Key | Type | Unit | Meaning |", "|---|---|---|---|"]
    lines += [f"| {k} | {t} | {u} | {m} |" for k, t, u, m in rows]
    return "\n    ".join(lines)


# Components of info["poincare"] (the proprioceptive Poincare sample at the clock reset).
POINCARE_COMPONENTS = ("hip_angle_error_1 [rad]", "hip_angle_error_2 [rad]",
                       "hip_speed_error_1 [rad/s]", "hip_speed_error_2 [rad/s]")


RESET_OPTIONS = ("track_seed", "robot")  # reset(options=...): the keys the single env reads


def check_options(options: Any, known: tuple[str, ...]) -> None:
    """Refuse ``reset(options=...)`` that is not a mapping or has a key the env does not
    read (a misspelt key would otherwise be ignored without a word)."""
    if options is None:
        return
    if not isinstance(options, dict):
        raise TypeError(f"reset: options must be a dict or None, got {type(options).__name__}")
    unknown = sorted(str(k) for k in options if k not in known)
    if unknown:
        raise ValueError(f"reset: unknown option(s) {unknown}; this env reads {list(known)}")


def draw_track(spec, rng: np.random.Generator, options: dict | None) -> tuple[Track, int]:
    """(track, track seed) of an episode: a fixed track as given (seed -1); for a random
    preset a track seed from the training range (``track.TRAIN_TRACK_SEEDS``), drawn from
    ``rng``, or ``options["track_seed"]`` (e.g. a held-out one, ``heldout_track_seed``)."""
    chosen = (options or {}).get("track_seed")
    if not isinstance(spec, str):
        if chosen is not None:
            raise ValueError("options['track_seed'] needs a random track preset ('random', "
                             "'random-table1')")
        return spec, -1
    seed = int(rng.integers(TRAIN_TRACK_SEEDS)) if chosen is None else chosen
    return track_from_seed(spec, seed), int(seed)


def proprio_observation(shape: tuple[int, ...], sl: dict[str, slice], stride,
                        energy: float, poincare: np.ndarray, gait: Gait) -> np.ndarray:
    """The proprioceptive fields of the observation (float64, unclipped): RMS of the stride's
    hip angle and speed errors and torques (none at a reset: ``stride`` None), the motor
    energy [J], the Poincare sample and the gait."""
    obs = np.zeros(shape, np.float64)
    if stride is not None:
        n = len(stride["t"])
        chan = np.empty((n, 6))
        np.subtract(stride["hip_angle"], stride["ref_angle"], out=chan[:, 0:2])
        np.subtract(stride["hip_speed"], stride["ref_speed"], out=chan[:, 2:4])
        chan[:, 4:6] = stride["torque"]
        obs[0:6] = np.sqrt(np.einsum("ij,ij->j", chan, chan) / n)
        obs[sl["motor_energy"]] = energy
    obs[sl["hip_angle_error_reset"]] = poincare[:2]
    obs[sl["hip_speed_error_reset"]] = poincare[2:]
    obs[sl["gait"]] = (gait.period, gait.duty, gait.sweep, gait.offset)
    return obs


class BipedRHexEnv(gym.Env):
    """
    ## Description

    The Biped RHex of Komsuoglu (2010), Section III: a point body with its pitch locked, two
    point feet on spring-damper prismatic legs, and DC-motor hips under PD control tracking a
    Buehler clock; the two virtual legs (tripods) run pi out of phase. It walks over a track of
    ground segments with the compliant contact of the paper's Eq. 7, simulated in pymunk at a
    fixed substep. One ``step`` is one stride (one clock period): the action picks the gait of
    that stride, applied at the clock reset.

    ## Action Space

    ``action_mode="discrete"`` (default): ``Discrete(G)``, index into the gait library
    (``env.unwrapped.gait_names``; see ``rhex_gym/world/gaits.py``). ``BipedRHex-v2``: all twelve,
    fast, default, long, short, slow, cautious, crawl, run, allround, wade, trudge, glide;
    ``BipedRHex-v1``: the first nine (``gaits.V1_GAITS``). A gait's index is the same in both.

    ``action_mode="continuous"``: ``Box(-1, 1, (4,), float32)`` mapped linearly onto:

    | Num | Action | Min | Max | Unit |
    |---|---|---|---|---|
    | 0 | clock period t_c | 0.40 | 1.00 | s |
    | 1 | duty factor t_s / t_c | 0.55 | 0.75 | - |
    | 2 | stance sweep phi_s | 0.60 | 1.50 | rad |
    | 3 | stance offset phi_0 | -0.20 | 0.20 | rad |

    For t_c, duty and phi_s the smallest ranges holding every library gait (phi_0: twice the
    library's +-0.1 rad); ``rhex_gym.world.gaits.continuous_from_gait`` gives the action of a
    library gait. Not every clock in it crosses every ground well: fast clocks swim slowly
    on sand and mud, some are faster than the motors can follow. ``clock_box`` sets other
    ranges (``gaits.WIDE_CLOCK_BOX``: t_c from 0.35 s, duty from 0.45, phi_s to 1.65 rad,
    phi_0 within +-0.30 rad); ``env.unwrapped.clock_ranges`` holds the ranges in force.

    Actions outside the space (or NaN) raise ``ValueError``.

    ## Observation Space

    ``Box(float32)``, proprioceptive only (hip encoders, motor drivers, the clock), per stride.
    Slices by name: ``env.unwrapped.obs_slices``. Values are clipped to the bounds.

    OBS_TABLE

    ``privileged=True`` appends the true ground under the body, the oracle arm of the RL
    experiments: ``log10_stiffness`` [log10 N/m], ``bearing`` [N] (0: firm), ``hardening``
    [N/m], ``friction`` (2: never slips). ``privileged_preview=d`` (> 0, in metres; with or
    without ``privileged``) appends, last, the same four for the ground at the single point
    ``d`` ahead of the body (``log10_stiffness_ahead``, ...; past the track's end, its last
    segment): a look-ahead sensor, which no proprioceptive classifier can be.

    ## Rewards

    ``reward = reward_forward + reward_energy`` with
    ``reward_forward = forward_reward_weight * dx`` (dx: body progress in the stride [m]) and
    ``reward_energy = -energy_cost_weight * (E + P_idle t) / (M g)`` (E: motor electrical
    energy of the stride [J], P_idle the electronics' power [W] over the stride's duration t,
    M the robot's mass). Per stride, ``reward = dx (w_f - w_e CoT)`` with
    CoT = (E + P_idle t) / (M g dx) the cost of transport: with the defaults, moving pays while
    CoT < 4, and a slow gait pays for its time through P_idle. Both terms are in ``info``.

    ## Starting State

    Body at x = 0.3 m moving at the gait's nominal speed, legs on their clock references at
    the reset, feet at rest length or on the surface; body height and speed perturbed by
    uniform noise of ``reset_noise_scale`` (m, m/s) drawn from ``np_random``.

    ## Episode End

    Termination: a fall (body height below 0.05 m) or a non-finite state
    (``info["diverged"] = True``; the observation is then zeros, the reward 0). Soft ground
    itself never terminates: on sand and mud a wrong gait swims slowly, its body resting on
    the medium (the belly contact).
    Truncation: the body passes the end of the track (the walk is complete, not failed, so it
    is a truncation, unlike BipedalWalker's terminal end); a stall, the body advancing less
    than ``stall_distance`` over the last ``stall_time`` of simulated time
    (``info["stalled"]``); ``max_episode_steps`` of the registration (1000 strides).

    ## Arguments

    | Parameter | Type | Default | Description |
    |---|---|---|---|
    | track | str, Track, list | "table1" | preset, shipped track, .toml path, Track or segments |
    | action_mode | str | "discrete" | "discrete" (gait library) or "continuous" |
    | gaits | list[str] or None | None | library gaits to offer (None: all; v1: the first nine) |
    | privileged | bool | False | append the true ground (stiffness, bearing, hardening, friction) |
    | privileged_preview | float | 0.0 | d [m]: if > 0, append the true ground d ahead of the body |
    | forward_reward_weight | float | 1.0 | w_f [1/m] |
    | energy_cost_weight | float | 0.25 | w_e [-] |
    | idle_power | float | 5.0 | P_idle [W], electronics (counted in the cost of transport) |
    | reset_noise_scale | float | 0.005 | initial-state noise [m, m/s] |
    | stall_distance | float | 0.05 | a stall: less progress than this [m] ... |
    | stall_time | float | 10.0 | ... over this much simulated time [s] (0: never) |
    | robot | RobotParams | default | the nominal robot's parameters |
    | robot_variation | None, str, dict | None | per-episode ranges of robot parameters (below) |
    | sensor | None, str, dict | None | the hip encoders' model (below; None: perfect) |
    | clock_box | dict or None | None | {field: (lo, hi)} [s, -, rad, rad]: the box (None: above) |
    | sim | SimParams | default | substep dt and trace rate |
    | engine | str or None | None | "kernel", "reference" or "auto" (None: $RHEX_GYM_ENGINE) |
    | render_mode | str or None | None | "human", "rgb_array" or "rgb_array_list" |

    ``robot_variation`` (domain randomisation): a mapping of ``RobotParams`` field -> (lo, hi)
    factors of the nominal ``robot``'s value, drawn uniformly at each reset from ``np_random``
    (``rhex_gym/world/variation.py``); ``"default"`` is ``variation.DEFAULT_VARIATION`` (body and
    foot mass, leg stiffness and damping +-20%; stall torque and no-load speed +-15%, with
    the reason of each). ``reset(options={"robot": {"body_mass": 3.0}})`` fixes fields for
    that episode (with or without variation). ``info["robot"]`` gives the values in force.
    None (the default): one robot, nothing drawn. ``reset(options=...)`` reads ``robot`` and
    ``track_seed`` (below); any other key is refused by name.

    ``sensor``: what the hip encoders measure (``rhex_gym/world/sensors.py``): white noise, counts
    per revolution, a per-episode zero offset of each hip; ``"default"`` is
    ``sensors.DEFAULT_SENSOR`` (14-bit encoder, 0.5 mrad noise, +-0.01 rad offset, with the
    reason of each), or a ``SensorModel`` or a mapping of its fields. It changes the
    observation, the Poincare sample and ``info["stride"]`` (the classifier's input), never
    the physics; ``info["stride_true"]`` then holds the true trace. None (the default):
    perfect sensors, nothing drawn.

    ``engine``: "kernel" runs the compiled stride kernel (built at install) and raises if it
    is not there; "reference" the readable reference loop (``reference_loop.py``), about 60x
    slower; "auto" (the default) the kernel, else the reference loop with one warning. Both
    give the same trajectories bit for bit; ``env.unwrapped.engine`` says which runs.

    Track presets: table1, mixed, random (all grounds of ``grounds.py``, a new track at each
    reset), random-table1, rigid, uniform:K; shipped tracks: off_table
    (``track.shipped_tracks()``). A random preset's track comes from a track seed
    (``info["track_seed"]`` at reset), drawn from the training range
    ``track.TRAIN_TRACK_SEEDS``; ``reset(options={"track_seed": s})`` picks one, e.g. the
    held-out track ``track.heldout_track_seed(k)``, outside that range.

    ## Info

    At ``step``:

    STEP_INFO_TABLE

    At ``reset``:

    RESET_INFO_TABLE

    ## Version History

    * v2: the twelve gaits of the library (``Discrete(12)``): v1's nine and ``wade``,
      ``trudge`` and ``glide``, the best admitted clocks on sand, mud and ice
      (``docs/gait_library.md``); the same physics as v1. ``BipedRHex-v1`` stays registered
      with the first nine gaits, the action set of the nine-gait policies in ``results/``.
    * v1: granular sand and viscoplastic mud (resistive force theory; ``world/grounds.py``), a
      belly contact, no bog-down termination, stall truncation; the firm grounds unchanged.
    * v0: initial version (removed: its sand and mud ended an episode at a 5 cm footprint).
    """

    # frames at 25 per simulated second, drawn inside each stride (one every 40 ms of sim time)
    metadata = {"render_modes": ["human", "rgb_array", "rgb_array_list"], "render_fps": 25}
    provides_stride_trace = True  # info["stride"]: what the terrain-label wrapper reads

    def __init__(self, track: Any = "table1", action_mode: str = "discrete",
                 gaits: list[str] | tuple[str, ...] | None = None, privileged: bool = False,
                 privileged_preview: float = 0.0,
                 forward_reward_weight: float = 1.0, energy_cost_weight: float = 0.25,
                 idle_power: float = 5.0, reset_noise_scale: float = 0.005,
                 stall_distance: float = 0.05, stall_time: float = 10.0,
                 robot: RobotParams | None = None, sim: SimParams | None = None,
                 render_mode: str | None = None, engine: str | None = None,
                 robot_variation: Any = None, sensor: Any = None, clock_box: Any = None):
        if action_mode not in ("discrete", "continuous"):
            raise ValueError(f"action_mode must be 'discrete' or 'continuous', got {action_mode!r}")
        if clock_box is not None and action_mode != "continuous":
            raise ValueError(f"clock_box is the continuous action's box: it needs "
                             f"action_mode='continuous', got action_mode={action_mode!r}")
        # the clock ranges that the continuous action's [-1, 1]^4 maps onto (gaits.py)
        self.clock_ranges = check_clock_box(clock_box)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or "
                             f"None, got {render_mode!r}")
        for name, value in (("forward_reward_weight", forward_reward_weight),
                            ("energy_cost_weight", energy_cost_weight),
                            ("idle_power", idle_power),
                            ("reset_noise_scale", reset_noise_scale),
                            ("stall_distance", stall_distance), ("stall_time", stall_time),
                            ("privileged_preview", privileged_preview)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        self._track_spec = resolve_track(track)
        self.action_mode = action_mode
        self.gait_library = library(gaits)
        self.gait_names = tuple(name for name, _ in self.gait_library)
        names = [n for n, _ in self.gait_library]
        self.default_action = names.index(DEFAULT_GAIT) if DEFAULT_GAIT in names else 0
        self.privileged = bool(privileged)
        self.privileged_preview = float(privileged_preview)
        self.forward_reward_weight = float(forward_reward_weight)
        self.energy_cost_weight = float(energy_cost_weight)
        self.idle_power = float(idle_power)
        self.reset_noise_scale = float(reset_noise_scale)
        self.stall_distance = float(stall_distance)
        self.stall_time = float(stall_time)
        self.robot = RobotParams() if robot is None else check_robot(robot)
        self.robot_variation = check_variation(robot_variation)
        self.sensor = check_sensor(sensor)
        self._offsets = np.zeros(2)  # each hip's zero offset this episode [rad]
        if sim is not None and not isinstance(sim, SimParams):
            raise TypeError(f"sim must be a rhex_gym.world.params.SimParams, got "
                            f"{type(sim).__name__}")
        self.sim_params = sim or SimParams()
        self.render_mode = render_mode
        # "kernel" (compiled, ``_stride.c``) or "reference" (``reference_loop.py``): which
        # runs the physics; the same trajectories bit for bit (``kernel.py``)
        self.engine = "reference" if kernel.choose(engine) is None else "kernel"

        fields = obs_spec.proprio_fields(upper_robot(self.robot, self.robot_variation))
        if self.privileged:
            fields = fields + obs_spec.PRIVILEGED_FIELDS
        if self.privileged_preview > 0.0:
            fields = fields + obs_spec.PREVIEW_FIELDS
        self.obs_fields = fields
        self.obs_slices = obs_spec.layout(fields)
        low, high = obs_spec.bounds(fields)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        if action_mode == "discrete":
            self.action_space = spaces.Discrete(len(self.gait_library))
        else:
            self.action_space = spaces.Box(-1.0, 1.0, (len(self.clock_ranges),), np.float32)

        if isinstance(self._track_spec, Track):
            check_stiffness(self._track_spec, stiffest_case(self.robot, self.robot_variation),
                            self.sim_params)
        self.track: Track | None = None
        self.sim: BipedSim | None = None
        self._renderer = None
        self._frames: list[np.ndarray] = []
        self._frame_gait: Gait | None = None
        self._video = None  # a RecordVideo wrapper taking every frame (set_record_video_wrapper)
        self._video_frames = 0
        self._last: StrideRecord | None = None

    # -- helpers --------------------------------------------------------------------------
    def gait_for(self, action: Any) -> Gait:
        """The Gait an action selects; raises ValueError for actions outside the space."""
        if self.action_mode == "discrete":
            if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)):
                if isinstance(action, np.ndarray) and action.shape == () and \
                        np.issubdtype(action.dtype, np.integer):
                    action = int(action)
                else:
                    raise ValueError(f"action must be an integer gait index in "
                                     f"[0, {self.action_space.n}), got {action!r}")
            if not 0 <= int(action) < self.action_space.n:
                raise ValueError(f"action must be a gait index in [0, {self.action_space.n}), "
                                 f"got {action!r}")
            return self.gait_library[int(action)][1]
        a = np.asarray(action, dtype=np.float64)
        values = a.tolist() if a.shape == self.action_space.shape else None
        if values is None or not all(math.isfinite(v) and abs(v) <= 1.0 + 1e-6 for v in values):
            raise ValueError(f"action must be a finite array of shape {self.action_space.shape} "
                             f"in [-1, 1], got {action!r}")
        # np.clip(a, -1, 1), in Python floats
        return gait_from_continuous([min(max(v, -1.0), 1.0) for v in values], self.clock_ranges)

    def reward_weights(self) -> RewardWeights:
        """The reward's weights in force (``stride_outcome``)."""
        return RewardWeights(self.forward_reward_weight, self.energy_cost_weight,
                             self.idle_power, self.sim_params.dt)

    def _terrain(self, x: float) -> dict[str, float]:
        return self.track.segment_at(x).ground_info()

    def _ground(self, x: float) -> str:
        return ground_name(self.track.segment_at(x))

    def _write_ground(self, obs: np.ndarray, x: float, suffix: str) -> None:
        """The privileged fields (``suffix`` "" or "_ahead") for the true ground at x [m]."""
        values = obs_spec.privileged_values(self.track.segment_at(x))
        for f, v in zip(obs_spec.PRIVILEGED_FIELDS, values, strict=True):
            obs[self.obs_slices[f.name + suffix]] = v

    def _observation(self, rec: StrideRecord | None, stride, poincare: np.ndarray,
                     gait: Gait) -> np.ndarray:
        """The observation vector (see the table in the class docstring), clipped to bounds."""
        obs = proprio_observation(self.observation_space.shape, self.obs_slices,
                                  None if rec is None else stride,
                                  0.0 if rec is None else rec.log.energy, poincare, gait)
        if self.privileged:
            self._write_ground(obs, self.sim.body_x(), "")
        if self.privileged_preview > 0.0:
            self._write_ground(obs, self.sim.body_x() + self.privileged_preview, "_ahead")
        if not np.isfinite(obs).all():
            obs = np.nan_to_num(obs, nan=0.0, posinf=0.0, neginf=0.0)
        return np.clip(obs, self.observation_space.low, self.observation_space.high).astype(
            np.float32)

    # -- Gymnasium API ----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        check_options(options, RESET_OPTIONS)
        super().reset(seed=seed)
        self.track, self.track_seed = draw_track(self._track_spec, self.np_random, options)
        gait = self.gait_library[self.default_action][1]
        fixed = fixed_values(options["robot"], self.robot) if options and "robot" in options \
            else None
        robot = draw_robot(self.robot, self.robot_variation, self.np_random, fixed)
        self.sim = BipedSim(robot, self.sim_params, self.track, gait, rng=self.np_random,
                            noise_scale=self.reset_noise_scale, engine=self.engine)
        self._x_start = self.sim.body_x()
        self._last = None
        self._progress = [(0.0, self._x_start)]  # (sim time [s], x [m]) at each stride end
        self._offsets = draw_offsets(self.sensor, self.np_random)
        poincare = self.sim.reset_sample(gait)
        if self.sensor is not None:
            poincare = measure_reset(self.sensor, poincare,
                                     self.sim.clock_table(gait).sample_angle[:, 0],
                                     self._offsets, self.np_random)
        obs = self._observation(None, {}, poincare, gait)
        info = {"x": self._x_start, "terrain": self._terrain(self._x_start),
                "ground": self._ground(self._x_start),
                "poincare": poincare, "track_length": self.track.length,
                "track_seed": self.track_seed, "robot": robot_info(robot)}
        self._frame_gait = gait
        if self.render_mode == "human":
            self.render()
        elif self.render_mode is not None:
            self._frames = [self._draw()]
        return obs, info

    def step(self, action: Any):
        if self.sim is None:
            raise RuntimeError("BipedRHexEnv.step() called before reset()")
        gait = self.gait_for(action)
        self._frame_gait = gait
        recording = self._video is not None and getattr(self._video, "recording", False)
        if self.render_mode is None or (self.render_mode == "rgb_array" and not recording):
            rec = self.sim.run_stride(gait)  # rgb_array: render() draws the state when asked
            self._frames = []
        else:  # frames from inside the stride, render_fps per simulated second
            every = max(1, round(1.0 / (self.metadata["render_fps"] * self.sim_params.dt)))
            self._video_frames = 0
            rec = self.sim.run_stride(gait, frame_every=every, on_frame=self._frame,
                                      first_frame=getattr(self.sim, "next_frame", every))
            if self._video_frames:  # RecordVideo captures the stride's last frame itself
                self._video.recorded_frames.pop()
        self._last = rec
        log = rec.log
        diverged = log.diverged
        stride = true_stride = self.sim.stride_trace(rec)
        if self.sensor is not None:
            stride = measured_trace(self.sensor, true_stride, self.sim_params.trace_period,
                                    self._offsets, self.np_random)
        poincare = self.sim.poincare_sample(stride)
        out = dict(zip(OUTCOME_FIELDS, stride_outcome(
            self.reward_weights(), rec.x_start, rec.x_end, log.n_done, log.energy,
            log.min_foot_height, log.slip_substeps, log.belly_substeps, diverged,
            self.sim.robot.total_mass * GRAVITY), strict=True))
        x = rec.x_end
        terminated = bool(log.fell or diverged)
        stalled = not terminated and self._stalled(x)
        truncated = bool(not terminated and (x >= self.track.length or stalled))
        obs = (np.zeros(self.observation_space.shape, np.float32) if diverged
               else self._observation(rec, stride, poincare, gait))
        info = {
            "stride": stride,
            "poincare": np.nan_to_num(poincare),
            "terrain": self._terrain(x if math.isfinite(x) else 0.0),
            "ground": self._ground(x if math.isfinite(x) else 0.0),
            "x": x,
            "gait": {"index": int(action) if self.action_mode == "discrete" else -1,
                     "period": gait.period, "duty": gait.duty, "sweep": gait.sweep,
                     "offset": gait.offset},
            "forward_speed": out["forward_speed"],
            "sim_time": out["sim_time"],
            "energy": out["energy"],
            "energy_total": out["energy_total"],
            "cost_of_transport": out["cost_of_transport"],
            "reward_forward": out["reward_forward"],
            "reward_energy": out["reward_energy"],
            "touchdowns": np.array(rec.touchdowns, np.int64),
            "max_sink": out["max_sink"],
            "slip_fraction": out["slip_fraction"],
            "fell": bool(log.fell),
            "stalled": bool(stalled),
            "max_footprint_depth": self.sim.footprint_depth(),
            "belly_fraction": out["belly_fraction"],
            "body_height": float(self.sim.body.position.y),
            "diverged": bool(diverged),
            "robot": robot_info(self.sim.robot),
        }
        if self.sensor is not None:
            info["stride_true"] = true_stride
        return obs, out["reward"], terminated, truncated, info

    def _stalled(self, x: float) -> bool:
        """Record the stride's end; True when the body advanced less than stall_distance [m]
        over the last stall_time [s] of simulated time."""
        t = self.sim.time
        self._progress.append((t, x))
        if self.stall_time <= 0.0 or t < self.stall_time:
            return False
        while len(self._progress) > 1 and self._progress[1][0] <= t - self.stall_time:
            self._progress.pop(0)
        return x - self._progress[0][1] < self.stall_distance

    def _draw(self):
        if self._renderer is None:
            from .render import Renderer

            self._renderer = Renderer("human" if self.render_mode == "human" else "rgb_array",
                                      self.metadata["render_fps"])
        return self._renderer.draw(self)

    def _frame(self) -> None:
        """A frame from inside a stride: shown (human), kept (rgb_array: the latest) or
        collected (rgb_array_list: all since the last render()); and handed to a registered
        ``RecordVideo`` that is recording."""
        frame = self._draw()
        if self.render_mode == "rgb_array":
            self._frames = [frame]
        elif self.render_mode == "rgb_array_list":
            self._frames.append(frame)
        video = self._video
        if video is not None and frame is not None and getattr(video, "recording", False):
            video.recorded_frames.append(frame)
            self._video_frames += 1

    def set_record_video_wrapper(self, wrapper) -> None:
        """Let a ``gymnasium.wrappers.RecordVideo`` around this env record every frame from
        inside each stride (as highway-env does), so its video plays at true speed:
        ``env = RecordVideo(gym.make(..., render_mode="rgb_array"), folder);
        env.unwrapped.set_record_video_wrapper(env)``. Without it, RecordVideo takes one
        frame per step (one per stride)."""
        self._video = wrapper

    def render(self):
        """human: draws now (and ``step`` shows the frames of the stride as it runs);
        rgb_array: the current state (H, W, 3); rgb_array_list: every frame since the last
        call, 25 per simulated second, so a video of them at ``metadata["render_fps"]`` plays
        at true speed (about 0.7 MB a frame: call it every step)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode= to "
                            "gym.make")
            return None
        if self.render_mode == "human":
            self._draw()
            return None
        if self.render_mode == "rgb_array":
            return self._draw()  # during a recording, the stride's own frames went to it
        if not self._frames:
            self._frames = [self._draw()]
        frames, self._frames = self._frames, []
        return frames

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_renderer"] = None
        state["_video"] = None
        return state


BipedRHexEnv.__doc__ = BipedRHexEnv.__doc__.replace(
    "OBS_TABLE", obs_spec.markdown_table(obs_spec.proprio_fields(RobotParams())).replace(
        "\n", "\n    ")).replace(
    "STEP_INFO_TABLE", info_table(STEP_INFO + SENSOR_INFO)).replace(
    "RESET_INFO_TABLE", info_table(RESET_INFO))
