"""BipedRHexVectorEnv: N BipedRHex-v2 robots in one process, one pymunk Space, one call of the
stride kernel per stride.

``gym.make_vec("rhex_gym:BipedRHex-v2", num_envs=N, vectorization_mode="vector_entry_point")``
returns it. See :class:`BipedRHexVectorEnv`.
"""

from __future__ import annotations

import functools
from types import SimpleNamespace
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .env import BipedRHexEnv, check_options, draw_track, proprio_observation
from .physics import kernel
from .physics.sim import BipedSim, SimState, StrideBlock, StrideTrace, check_stiffness, stride_trace
from .physics.stride_sim import BatchStride, StrideSim, group_by_gait, lru_lookup
from .physics.track_arrays import TERRAIN_FIELDS
from .stride_outcome import OUTCOME_FIELDS, stride_outcome
from .world.gait import Gait
from .world.params import GRAVITY
from .world.sensors import draw_offsets, measure, measure_reset, measured_trace
from .world.track import Track, resolve_track
from .world.variation import draw_robot, fixed_values, robot_info, stiffest_case

OBS_CHUNK = 64  # sub-envs whose stride observations are computed together (about 2 MB)

# reset(options=...): the keys the vector env reads
VECTOR_RESET_OPTIONS = ("reset_mask", "track_seeds", "robot")


class BipedRHexVectorEnv(VectorEnv):
    """
    ``num_envs`` BipedRHex-v2 robots stepped together: the same physics, spaces, reward and
    episode end as :class:`rhex_gym.env.BipedRHexEnv` (see its reference), for the same seeds
    the same trajectories bit for bit, and one pymunk Space for all robots, stepped by the
    same stride kernel as the single env (``stride_sim.py``).

    ## Arguments

    ``num_envs`` and every argument of the single env (``track``, ``action_mode``, ``gaits``,
    ``privileged``, ``privileged_preview``, the reward weights, ``reset_noise_scale``,
    ``stall_distance``, ``stall_time``, ``robot``, ``robot_variation``, ``sensor``, ``sim``,
    ``engine``), plus:

    | Parameter | Default | Description |
    |---|---|---|
    | max_episode_steps | None | truncate after this many strides (make_vec: 1000) |
    | autoreset_mode | "next_step" | ``NEXT_STEP`` or ``SAME_STEP`` (or "same_step") |
    | traces | False | each sub-env's ``StrideTrace`` in ``info["stride"]`` |
    | render_mode | None | "rgb_array": ``render()`` gives one frame per sub-env |
    | tracks | None | one track spec per sub-env (instead of ``track`` for all) |

    ``self.engine`` says which engine runs ("kernel" or "reference", as the single env).

    ``gym.make_vec`` passes the registration's ``max_episode_steps`` (1000 strides); the label
    wrapper turns ``traces`` on.

    Each sub-env has its own track and its own random generator: ``reset(seed=s)`` seeds
    sub-env i with s + i (as Gymnasium's ``SyncVectorEnv``), so sub-env i replays a single env
    reset with seed s + i; random tracks are drawn from that generator at each of its resets.

    ## Step

    One ``step`` is one stride of every sub-env, whatever its gait's period. A robot whose
    stride is shorter than the longest waits, its state saved, until the longest ends; its
    idle substeps are not simulated time. With ``NEXT_STEP`` autoreset (the default), the
    step after a sub-env's episode ended resets that sub-env (its action is ignored; reward 0,
    not terminated, not truncated, its reset ``info``). With ``SAME_STEP``, it is reset within
    the step that ended it, and ``info["final_obs"]``, ``info["final_info"]`` hold the end.

    ## Info

    Arrays over sub-envs, each with a boolean mask ``_key`` (True where the sub-env stepped):
    the single env's keys ``x``, ``forward_speed``, ``energy``, ``energy_total``,
    ``cost_of_transport``, ``reward_forward``, ``reward_energy``, ``touchdowns`` (N, 2),
    ``max_sink``, ``slip_fraction``, ``fell``, ``stalled``, ``max_footprint_depth``,
    ``belly_fraction``, ``body_height``, ``diverged``, ``poincare`` (N, 4); ``gait`` and
    ``terrain`` as dicts of arrays (``gait["index"]``: -1 for continuous actions); ``ground``
    an object array of the grounds' library names; ``robot`` a dict of arrays, each sub-env's
    parameters in force (``robot_variation`` draws them per sub-env and episode from the
    sub-env's generator; ``reset(options={"robot": {...}})`` fixes fields for every sub-env
    reset, or a list of one mapping or None per sub-env, and they stay fixed through that
    sub-env's autoresets until a ``reset()`` resets it again);
    ``sim_time`` (N,) [s], the
    simulated time of the stride. Reset info: ``x``, ``poincare``, ``track_length``,
    ``track_seed``, ``terrain``, ``ground``; ``reset(options={"track_seeds": [...]})`` gives
    sub-env i the track seed ``track_seeds[i]`` (None: drawn from the training range). ``stride``
    (object array of ``StrideTrace``) only with ``traces=True``; with a ``sensor`` model it is
    what the encoders measured, and ``stride_true`` the true traces (also with
    ``traces=True``).
    A sub-env whose state became non-finite is terminated with ``diverged`` True and is reset
    on its own; the others are untouched.

    ``reset(options=...)`` reads ``reset_mask``, ``track_seeds`` and ``robot``; any other key
    is refused by name.
    """

    def __init__(self, num_envs: int = 1, max_episode_steps: int | None = None,
                 autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
                 traces: bool = False, render_mode: str | None = None,
                 tracks: list | None = None, **kwargs: Any):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or \
                num_envs < 1:
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        if max_episode_steps is not None and (isinstance(max_episode_steps, bool) or not
                                              isinstance(max_episode_steps, (int, np.integer))
                                              or max_episode_steps < 1):
            raise ValueError(f"max_episode_steps must be an int >= 1 or None, got "
                             f"{max_episode_steps!r}")
        aliases = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP}
        try:
            self.autoreset_mode = aliases.get(autoreset_mode) or AutoresetMode(autoreset_mode)
        except (ValueError, TypeError):
            raise ValueError(f"autoreset_mode must be one of "
                             f"{[m.value for m in AutoresetMode] + list(aliases)}, got "
                             f"{autoreset_mode!r}"
                             ) from None
        if self.autoreset_mode == AutoresetMode.DISABLED:
            raise ValueError("autoreset_mode 'Disabled' is not supported; use 'NextStep' or "
                             "'SameStep'")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be 'rgb_array' or None, got {render_mode!r}")
        self.template = BipedRHexEnv(**kwargs)  # validates the arguments, holds the spaces
        t = self.template
        self.num_envs = n = int(num_envs)
        if tracks is not None:
            if "track" in kwargs:
                raise ValueError("give either track (all sub-envs) or tracks (one per sub-env)")
            if not isinstance(tracks, (list, tuple)) or len(tracks) != n:
                raise ValueError(f"tracks must be a list of {n} track specs (one per sub-env), "
                                 f"got {type(tracks).__name__} of length "
                                 f"{len(tracks) if hasattr(tracks, '__len__') else '?'}")
            self._specs = []
            for i, spec in enumerate(tracks):
                try:
                    resolved = resolve_track(spec)
                    if isinstance(resolved, Track):
                        check_stiffness(resolved, stiffest_case(t.robot, t.robot_variation),
                                        t.sim_params)
                except ValueError as e:
                    raise ValueError(f"tracks[{i}]: {e}") from None
                self._specs.append(resolved)
        else:
            self._specs = [t._track_spec] * n
        self.max_episode_steps = max_episode_steps
        self.traces = bool(traces)
        self.render_mode = render_mode
        # one frame per stride (about 0.5 s of simulated time)
        self.metadata = {"autoreset_mode": self.autoreset_mode, "render_modes": ["rgb_array"],
                         "render_fps": 2}
        self.single_observation_space = t.observation_space
        self.single_action_space = t.action_space
        self.observation_space = batch_space(t.observation_space, n)
        self.action_space = batch_space(t.action_space, n)
        self.robot, self.sim_params = t.robot, t.sim_params
        self.gait_names = t.gait_names
        self.obs_slices = t.obs_slices
        self.vsim = StrideSim(n, t.robot, t.sim_params, t.engine)
        self.engine = self.vsim.engine
        self._rngs = [seeding.np_random(None)[0] for _ in range(n)]
        self.tracks: list[Track | None] = [None] * n
        self.track_seeds = np.full(n, -1, np.int64)
        self._gaits: list[Gait] = [t.gait_library[t.default_action][1]] * n
        self._progress: list[list[tuple[float, float]]] = [[] for _ in range(n)]
        self._steps = np.zeros(n, np.int64)
        self._needs_reset = np.zeros(n, bool)
        self._started = False
        self._low = t.observation_space.low.astype(np.float64)
        self._high = t.observation_space.high.astype(np.float64)
        self._renderer = None
        self.last_stride: BatchStride | None = None
        self.sensor = t.sensor
        self._fixed: list[dict | None] = [None] * n  # options["robot"] of each sub-env
        self._offsets = np.zeros((n, 2))  # each sub-env's hip zero offsets this episode [rad]
        self._all_rows = np.arange(n)
        self._length = np.full(n, np.nan)  # each sub-env's track length [m]
        self._weight = np.empty(n)  # each sub-env's robot weight [N]
        self._robot_keys = tuple(robot_info(t.robot))
        self._robot_table = np.empty((len(self._robot_keys), n))  # one row per field
        self._clocks: dict[Gait, _Clock] = {}  # per gait: what _stride_observations reads
        for i in range(n):
            self._set_robot_row(i)

    # -- reset ----------------------------------------------------------------------------
    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None):
        check_options(options, VECTOR_RESET_OPTIONS)
        n = self.num_envs
        super().reset(seed=seed if isinstance(seed, (int, np.integer)) and
                      not isinstance(seed, bool) else None)
        if seed is None:
            seeds = [None] * n
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"seed must be an int, None or a list of {n} seeds, got "
                                 f"{len(seeds)} seeds")
        mask = np.ones(n, bool)
        if options and "reset_mask" in options:
            mask = np.asarray(options["reset_mask"])
            if mask.dtype != np.bool_ or mask.shape != (n,):
                raise TypeError(f"options['reset_mask'] must be a bool array of shape ({n},), "
                                f"got {mask.dtype} {mask.shape}")
            if not mask.any():
                raise ValueError("options['reset_mask'] resets no sub-env (all False)")
        if not self._started and not mask.all():
            raise ValueError("the first reset() must reset every sub-env (no reset_mask)")
        track_seeds = (options or {}).get("track_seeds")
        if track_seeds is not None and len(track_seeds) != n:
            raise ValueError(f"options['track_seeds'] must give one track seed (or None) per "
                             f"sub-env, {n}, got {len(track_seeds)}")
        fixed = self._fixed_robots((options or {}).get("robot"))
        for i in np.flatnonzero(mask):
            if seeds[i] is not None or not self._started:
                self._rngs[i] = seeding.np_random(seeds[i])[0]
            self._fixed[i] = fixed[i]  # kept for this sub-env's autoresets
            self._reset_one(int(i), None if track_seeds is None else track_seeds[i])
        self._started = True
        obs, info = self._reset_obs_info(mask)
        self._obs = obs
        return obs.copy(), info

    def _fixed_robots(self, spec) -> list[dict | None]:
        """``options["robot"]``: one mapping of RobotParams fields for every sub-env reset, or a
        list of one mapping (or None) per sub-env."""
        n, nominal = self.num_envs, self.template.robot
        if spec is None:
            return [None] * n
        if isinstance(spec, (list, tuple)):
            if len(spec) != n:
                raise ValueError(f"options['robot']: a list needs one mapping (or None) per "
                                 f"sub-env, {n}, got {len(spec)}")
            return [None if s is None else fixed_values(s, nominal) for s in spec]
        return [fixed_values(spec, nominal)] * n

    def _reset_one(self, i: int, track_seed: int | None = None) -> None:
        t = self.template
        rng = self._rngs[i]
        track, self.track_seeds[i] = draw_track(self._specs[i], rng, {"track_seed": track_seed}
                                                if track_seed is not None else None)
        self.tracks[i] = track
        robot = draw_robot(t.robot, t.robot_variation, rng, self._fixed[i])
        if robot != self.vsim.robots[i]:
            self.vsim.set_robot(i, robot)
            self._set_robot_row(i)
        self._length[i] = track.length
        gait = t.gait_library[t.default_action][1]
        self._gaits[i] = gait
        self.vsim.reset_robot(i, track, gait, rng, t.reset_noise_scale)
        self._offsets[i] = draw_offsets(t.sensor, rng)
        self._progress[i] = [(0.0, self.vsim.body_x(i))]
        self._steps[i] = 0
        self._needs_reset[i] = False

    def _reset_obs_info(self, mask: np.ndarray) -> tuple[np.ndarray, dict]:
        n = self.num_envs
        state = self.vsim.state()
        poincare = self.vsim.reset_samples(self._gaits)
        obs = getattr(self, "_obs", np.zeros((n, *self.single_observation_space.shape),
                                             np.float32)).copy()
        rows = np.flatnonzero(mask)
        if self.sensor is not None:
            for i in rows.tolist():
                ref0 = self.vsim.clock_table(self._gaits[i]).sample_angle[:, 0]
                poincare[i] = measure_reset(self.sensor, poincare[i], ref0, self._offsets[i],
                                            self._rngs[i])
        x = state[0, :, 0]
        for i in rows:
            obs[i] = self._observation_one(i, None, poincare[i], self._gaits[i], x[i])
        info = {"x": x.copy(), "_x": mask.copy(), "poincare": poincare, "_poincare": mask.copy(),
                "track_length": self._length.copy(),
                "_track_length": mask.copy(), "track_seed": self.track_seeds.copy(),
                "_track_seed": mask.copy(), "terrain": self._terrain_info(x),
                "_terrain": mask.copy(), "ground": self._ground_names(x),
                "_ground": mask.copy(), "robot": self._robot_info(), "_robot": mask.copy()}
        return obs, info

    # -- observation ----------------------------------------------------------------------
    def _finish_obs(self, obs: np.ndarray, i: int, x: float) -> np.ndarray:
        self._privileged(obs[None], np.array([x]), np.array([i]))
        if not np.isfinite(obs).all():
            obs = np.nan_to_num(obs, nan=0.0, posinf=0.0, neginf=0.0)
        return np.clip(obs, self._low, self._high).astype(np.float32)

    def _observation_one(self, i: int, stride, poincare: np.ndarray, gait: Gait,
                         x: float, energy: float = 0.0) -> np.ndarray:
        """As ``BipedRHexEnv._observation`` for sub-env i."""
        obs = proprio_observation(self.single_observation_space.shape, self.obs_slices, stride,
                                  energy, poincare, gait)
        return self._finish_obs(obs, i, x)

    def _robot_info(self) -> dict[str, np.ndarray]:
        """Each sub-env's robot parameters in force, (N,) per RobotParams field (kept by
        ``_set_robot_row``: a robot changes only at a reset)."""
        return dict(zip(self._robot_keys, self._robot_table.copy(), strict=True))

    def _set_robot_row(self, i: int) -> None:
        """Sub-env i's row of the per-step robot arrays (its info, weight [N])."""
        self._robot_table[:, i] = list(robot_info(self.vsim.robots[i]).values())
        self._weight[i] = self.vsim.robots[i].total_mass * GRAVITY

    def _ground_names(self, x: np.ndarray, index: np.ndarray | None = None) -> np.ndarray:
        """The library name of the ground under each body (object array of str); ``index``:
        the segment under each body, if known (``TrackArrays.segment_under``)."""
        tracks = self.vsim.tracks
        index = tracks.segment_under(x) if index is None else index
        return tracks.names[self._all_rows, index]

    def _terrain_info(self, x: np.ndarray, index: np.ndarray | None = None
                      ) -> dict[str, np.ndarray]:
        """The true segment under each body (``Segment.ground_info``)."""
        tracks = self.vsim.tracks
        index = tracks.segment_under(x) if index is None else index
        values = tracks.fields[:, self._all_rows, index]  # one row per field
        return dict(zip(TERRAIN_FIELDS, values, strict=True))

    def _privileged(self, obs: np.ndarray, x: np.ndarray, rows: np.ndarray | None = None,
                    under: np.ndarray | None = None) -> None:
        """The privileged fields (float64) of the rows of ``obs``, the sub-envs ``rows``
        (None: all) with bodies at x [m]; as ``BipedRHexEnv._write_ground``. ``under``: the
        segment under each body of all sub-envs, if known (``TrackArrays.segment_under``)."""
        t, tracks, sl = self.template, self.vsim.tracks, self.obs_slices
        for on, suffix, dx in ((t.privileged, "", 0.0),
                               (t.privileged_preview > 0.0, "_ahead", t.privileged_preview)):
            if on:
                g = tracks.ground[self._all_rows, under] if under is not None and not dx \
                    and rows is None else tracks.at(tracks.ground, x + dx if dx else x, rows)
                for j, name in enumerate(("log10_stiffness", "bearing", "hardening",
                                          "friction")):
                    obs[:, sl[name + suffix]] = g[:, j:j + 1]

    # -- step -----------------------------------------------------------------------------
    def step(self, actions):
        if not self._started:
            raise RuntimeError("BipedRHexVectorEnv.step() called before reset()")
        n = self.num_envs
        t = self.template
        resetting = self._needs_reset.copy()
        any_reset = bool(resetting.any())
        stepping = ~resetting
        rows = np.flatnonzero(stepping).tolist() if any_reset else range(n)
        actions = np.asarray(actions)
        if actions.shape[:1] != (n,):
            raise ValueError(f"actions must have shape {self.action_space.shape}, got "
                             f"{actions.shape}")
        gaits: list[Gait | None] = [None] * n
        for i in rows:  # every action is checked before anything moves
            a = actions[i]
            if t.action_mode == "discrete":
                a = a.item() if isinstance(a, np.generic) or getattr(a, "shape", None) == () \
                    else a
            try:
                gaits[i] = t.gait_for(a)
            except ValueError as e:
                raise ValueError(f"sub-env {i}: {e}") from None
        if self.autoreset_mode == AutoresetMode.NEXT_STEP and any_reset:
            for i in np.flatnonzero(resetting):
                self._reset_one(int(i))
        rec = self.vsim.run_stride(gaits)
        self.last_stride = rec
        for i in rows:
            self._gaits[i] = gaits[i]
        obs, rewards, terminated, truncated, info = self._stride_results(rec, stepping, gaits,
                                                                         actions, not any_reset)
        if any_reset:  # NEXT_STEP: the sub-envs reset in this step
            r_obs, r_info = self._reset_obs_info(resetting)
            obs[resetting] = r_obs[resetting]
            info = self._merge(info, r_info, resetting)
        ended = terminated | truncated
        self._steps += stepping
        if self.autoreset_mode == AutoresetMode.SAME_STEP and ended.any():
            final_obs = np.full(n, None, object)
            for i in np.flatnonzero(ended):
                final_obs[i] = obs[i].copy()
            final_info = _masked(info, ended)  # the ended strides' info, for them only
            for i in np.flatnonzero(ended):
                self._reset_one(int(i))
            r_obs, r_info = self._reset_obs_info(ended)
            obs[ended] = r_obs[ended]
            # as Gymnasium's SyncVectorEnv: an ended sub-env's row holds its reset info only
            info = self._merge(_masked(info, ~ended), r_info, ended)
            info["final_obs"], info["_final_obs"] = final_obs, ended.copy()
            info["final_info"], info["_final_info"] = final_info, ended.copy()
        else:
            self._needs_reset = ended
        self._obs = obs
        return obs.copy(), rewards, terminated, truncated, info

    @staticmethod
    def _merge(info: dict, extra: dict, rows: np.ndarray) -> dict:
        """``extra``'s values for ``rows`` into ``info`` (masks or-ed)."""
        out = dict(info)
        for k, v in extra.items():
            if k.startswith("_"):
                continue
            mask = extra["_" + k] & rows
            if isinstance(v, dict):
                base = {kk: vv.copy() for kk, vv in out.get(k, {}).items()} if k in out else {
                    kk: np.full_like(vv, np.nan) for kk, vv in v.items()}
                for kk, vv in v.items():
                    base.setdefault(kk, np.full_like(vv, np.nan))[mask] = vv[mask]
                out[k] = base
            else:
                arr = out[k].copy() if k in out else np.zeros_like(v)
                arr[mask] = v[mask]
                out[k] = arr
            out["_" + k] = out.get("_" + k, np.zeros(len(rows), bool)) | mask
        return out

    def _stride_results(self, rec: BatchStride, stepping: np.ndarray, gaits, actions,
                        every: bool):
        """Observations, rewards, ends and info of the stride; ``every``: all sub-envs
        stepped (``stepping`` all True)."""
        n = self.num_envs
        t = self.template
        w = t.reward_weights()  # read each stride, as the single env does
        per_field = np.array([stride_outcome(w, *row) for row in zip(
            rec.x_start.tolist(), rec.x_end.tolist(), rec.n_done.tolist(), rec.energy.tolist(),
            rec.min_foot_height.tolist(), rec.slip_substeps.tolist(),
            rec.belly_substeps.tolist(), rec.diverged.tolist(), self._weight.tolist(),
            strict=True)]).T  # (fields, N)
        out = dict(zip(OUTCOME_FIELDS, per_field, strict=True))  # (N,) per field
        rewards = out.pop("reward")
        x = rec.x_end
        terminated = rec.fell | rec.diverged
        if not every:
            rewards[~stepping] = 0.0
            terminated &= stepping
        stalled = np.zeros(n, bool)
        for i, (go, x_i) in enumerate(zip((stepping & ~terminated).tolist(), x.tolist(),
                                         strict=True)):
            if go:
                stalled[i] = self._stalled(i, x_i)
        truncated = ((x >= self._length) | stalled) & ~terminated
        if self.max_episode_steps is not None:  # as TimeLimit: also on a terminating stride
            truncated |= self._steps >= self.max_episode_steps - 1
        if not every:
            truncated &= stepping
        under = self.vsim.tracks.segment_under(x)
        obs, poincare, strides, true_strides = self._stride_observations(rec, stepping, gaits,
                                                                         under)
        values = {
            "x": x, **out, "touchdowns": rec.touchdowns.T.copy(),
            "fell": rec.fell.copy() if every else rec.fell & stepping, "stalled": stalled,
            "max_footprint_depth": -self.vsim.leg["h"].min(axis=0),
            "body_height": self.vsim.saved[0, :, 1].copy(),  # each body at its stride's end
            "diverged": rec.diverged.copy() if every else rec.diverged & stepping,
            "poincare": poincare,
        }
        info: dict[str, Any] = {}
        k = len(values) + 4  # one mask per key
        masks = iter(np.ones((k, n), bool) if every else np.repeat(stepping[None], k, axis=0))
        for k, v in values.items():
            info[k] = v
            info["_" + k] = next(masks)
        if t.action_mode == "discrete" and every:
            index = np.asarray(actions).astype(np.int64)
        else:
            index = np.full(n, -1, np.int64)
            if t.action_mode == "discrete":
                index[stepping] = np.asarray(actions)[stepping].astype(np.int64)
        g = np.array([(gg.period, gg.duty, gg.sweep, gg.offset) if gg is not None else _NO_GAIT
                      for gg in gaits]).T
        info["gait"] = {"index": index, "period": g[0], "duty": g[1], "sweep": g[2],
                        "offset": g[3]}
        info["_gait"] = next(masks)
        info["terrain"] = self._terrain_info(x, under)
        info["_terrain"] = next(masks)
        info["ground"] = self._ground_names(x, under)
        info["_ground"] = next(masks)
        info["robot"] = self._robot_info()
        info["_robot"] = next(masks)
        if strides is not None:
            info["stride"], info["_stride"] = strides, stepping.copy()
        if true_strides is not None:
            info["stride_true"], info["_stride_true"] = true_strides, stepping.copy()
        return obs, rewards, terminated, truncated, info

    def _stride_observations(self, rec: BatchStride, stepping: np.ndarray, gaits,
                             under: np.ndarray):
        """(observations, Poincare samples (N, 4), StrideTraces or None) of the stride,
        computed for all sub-envs of one gait at once (without a sensor model, by the kernel's
        ``rhex_stride_obs``); a stride cut short (a fall) or a diverged one goes through the
        single env's functions. ``under``: the segment under each body."""
        n = self.num_envs
        period = self.sim_params.trace_period
        every = self.sim_params.substeps_per_sample
        # a sub-env that does not step resets in this step: its row is replaced
        obs64 = np.zeros((n, self._obs.shape[1]))
        poincare = np.zeros((n, 4))
        strides = np.empty(n, object) if self.traces else None  # None-filled
        true_strides = np.empty(n, object) if self.traces and self.sensor else None
        x = rec.x_end
        n_samples = (rec.n_done // every).tolist()
        diverged = rec.diverged.tolist()
        short = []
        compiled = self.vsim.module if self.sensor is None else None
        for gait, rows in self._gait_groups(gaits).items():  # not stepped: None
            if gait is None:
                continue
            table = self.vsim.clock_table(gait)
            m = table.sample_ref.shape[0] - 1
            cut = [i for i in rows.tolist() if n_samples[i] != m or diverged[i]]
            if cut:
                short += cut
                rows = np.setdiff1d(rows, cut)
                if not len(rows):
                    continue
            for lo in range(0, len(rows), OBS_CHUNK):  # chunks whose arrays stay in the cache
                chunk = rows[lo:lo + OBS_CHUNK]
                if compiled is not None:
                    self._compiled_strides(compiled, rec, chunk, table, gait, obs64, poincare,
                                           strides)
                else:
                    self._full_strides(rec, chunk, self._clock(gait), obs64, poincare, strides,
                                       true_strides)
        self._privileged(obs64, x, under=under)
        obs64 = finite_or_zero(obs64)
        np.maximum(obs64, self._low, out=obs64)  # np.clip: obs64 holds no NaN
        np.minimum(obs64, self._high, out=obs64)
        obs = obs64.astype(np.float32)
        for i in short:
            n_valid = int(rec.n_done[i]) // every
            st = true_st = stride_trace(self.vsim.clock_table(gaits[i]),
                                        rec.samples[:n_valid, :, i], rec.start_errors[:, i],
                                        gaits[i], period)
            if self.sensor is not None:
                st = measured_trace(self.sensor, true_st, period, self._offsets[i],
                                    self._rngs[i])
                if true_strides is not None:
                    true_strides[i] = true_st
            p = BipedSim.poincare_sample(st)
            poincare[i] = nan_to_num(p)
            obs[i] = 0.0 if rec.diverged[i] else self._observation_one(
                i, st, p, gaits[i], float(x[i]), float(rec.energy[i]))
            if strides is not None:
                strides[i] = st
        return obs, poincare, strides, true_strides

    def _gait_groups(self, gaits) -> dict[Gait | None, np.ndarray]:
        """``group_by_gait(gaits)``: the rows of each gait; every row (``_all_rows``) when all
        sub-envs play one gait."""
        first = gaits[0]
        if first is not None and all(g is first or g == first for g in gaits):
            return {first: self._all_rows}
        return group_by_gait(gaits)

    def _compiled_strides(self, module, rec: BatchStride, rows: np.ndarray, table, gait: Gait,
                          obs64: np.ndarray, poincare: np.ndarray,
                          strides: np.ndarray | None) -> None:
        """``_full_strides`` without a sensor model, in the kernel
        (``kernel.stride_observations``); the same values bit for bit."""
        m = table.sample_ref.shape[0] - 1
        rms, p, angle, hip_speed, ref_speed = kernel.stride_observations(
            module, rec.samples, m, rows, rec.start_errors, table.sample_ref,
            self.sim_params.trace_period, traces=strides is not None)
        cols = _columns(rows)
        self._put_observations(obs64, poincare, rows, cols, rms, rec.energy[cols], p,
                               (gait.period, gait.duty, gait.sweep, gait.offset))
        if strides is not None:
            self._traces(rows, self._clock(gait, ref_speed), angle, hip_speed,
                         rec.samples[:m, :, cols], strides)

    def _put_observations(self, obs64: np.ndarray, poincare: np.ndarray, rows: np.ndarray,
                          cols, rms: np.ndarray, energy: np.ndarray, p: np.ndarray,
                          gait_row) -> None:
        """The observations of the sub-envs ``rows`` (``cols``: the same, as ``_columns``)
        into ``obs64``: RMS channels (G, 6), motor energy (G,) [J], Poincare samples (G, 4)
        and the gait's fields; and the Poincare samples, non-finite values zeroed, into
        ``poincare``. In place when ``rows`` are every sub-env."""
        sl = self.obs_slices
        whole = len(rows) == len(obs64)  # every sub-env, in order
        o = obs64 if whole else np.zeros((len(rows), obs64.shape[1]))
        o[:, 0:6] = rms
        o[:, sl["motor_energy"]] = energy[:, None]
        o[:, sl["hip_angle_error_reset"]] = p[:, 0:2]
        o[:, sl["hip_speed_error_reset"]] = p[:, 2:4]
        o[:, sl["gait"]] = gait_row
        if not whole:
            obs64[cols] = o
        poincare[cols] = nan_to_num(p)

    def _traces(self, rows: np.ndarray, clock: _Clock, angle: np.ndarray, hip_speed: np.ndarray,
                samples: np.ndarray, strides: np.ndarray) -> None:
        """Each sub-env's ``StrideTrace`` of a gait's stride: hip angles (m + 1, 2, G) [rad],
        speeds (m, 2, G) [rad/s], trace samples (m, 4, G), into ``strides[rows]``."""
        common = clock.common
        block = StrideBlock(angle[:-1], hip_speed, common["ref_angle"], common["ref_speed"])
        for g, i in enumerate(rows.tolist()):
            strides[i] = StrideTrace({
                **common, "hip_angle": angle[:-1, :, g], "hip_speed": hip_speed[:, :, g],
                "torque": samples[:, 2:4, g], "end_angle": angle[-1, :, g]}, (block, g))

    def _full_strides(self, rec: BatchStride, rows: np.ndarray, clock: _Clock,
                      obs64: np.ndarray, poincare: np.ndarray, strides: np.ndarray | None,
                      true_strides: np.ndarray | None = None) -> None:
        """Observations, Poincare samples and traces of the sub-envs ``rows``, which played
        ``clock``'s gait for its whole stride of m samples; with a sensor model, of what each
        sub-env's encoders measured (``sensors.measure``, with its generator, as the single
        env)."""
        period = self.sim_params.trace_period
        m, ref, ref_speed = clock.m, clock.ref, clock.ref_speed
        common = clock.common if strides is not None else None
        cols = _columns(rows)
        samples = rec.samples[:m, :, cols]  # (m, 4, G)
        true_angle = angle = np.empty((m + 1, 2, len(rows)))  # ref + the errors since the reset
        np.add(ref[0], rec.start_errors[:, cols], out=angle[0])
        np.add(ref[1:], samples[:, 0:2], out=angle[1:])
        if self.sensor is None:
            hip_speed = np.subtract(angle[1:], angle[:-1]) / period  # np.diff(angle, axis=0)
        else:
            angle = np.empty_like(true_angle)
            hip_speed = np.empty((m, 2, len(rows)))
            for g, i in enumerate(rows.tolist()):
                angle[:, :, g], hip_speed[:, :, g] = measure(
                    self.sensor, true_angle[:, :, g], period, self._offsets[i], self._rngs[i])
        chan = np.empty((m, 6, len(rows)))  # the RMS channels, as proprio_observation's
        np.subtract(angle[:-1], ref[:-1], out=chan[:, 0:2])
        np.subtract(hip_speed, ref_speed, out=chan[:, 2:4])
        chan[:, 4:6] = samples[:, 2:4]
        p = np.empty((len(rows), 4))
        p[:, 0:2] = (angle[-1] - clock.end_ref).T
        p[:, 2:4] = (hip_speed[-1] - clock.end_speed).T
        self._put_observations(obs64, poincare, rows, cols,
                               np.sqrt(np.einsum("ijk,ijk->kj", chan, chan) / m),
                               rec.energy[cols], p, clock.gait_row)
        if strides is not None:
            self._traces(rows, clock, angle, hip_speed, samples, strides)
        if true_strides is not None:
            true_speed = np.diff(true_angle, axis=0) / period
            for g, i in enumerate(rows.tolist()):
                true_strides[i] = StrideTrace({
                    **common, "hip_angle": true_angle[:-1, :, g],
                    "hip_speed": true_speed[:, :, g], "torque": samples[:, 2:4, g],
                    "end_angle": true_angle[-1, :, g]})

    def _clock(self, gait: Gait, ref_speed: np.ndarray | None = None) -> _Clock:
        """What a stride's observation reads of ``gait``'s clock, cached as the clock tables
        (``StrideSim.clock_cache_size`` gaits, the least recently used dropped first);
        ``ref_speed``: its speed at the samples (m, 2) [rad/s] if known (the kernel's)."""
        return lru_lookup(self._clocks, gait, self.vsim.clock_cache_size, lambda: _Clock(
            self.vsim.clock_table(gait), gait, self.sim_params.trace_period, ref_speed))

    def _stalled(self, i: int, x: float) -> bool:
        """As ``BipedRHexEnv._stalled`` for sub-env i."""
        t = self.template
        now = float(self.vsim.time[i])
        progress = self._progress[i]
        progress.append((now, x))
        if t.stall_time <= 0.0 or now < t.stall_time:
            return False
        while len(progress) > 1 and progress[1][0] <= now - t.stall_time:
            progress.pop(0)
        return x - progress[0][1] < t.stall_distance

    # -- rendering ------------------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self._renderer is None:
            from .render import Renderer

            self._renderer = Renderer("rgb_array", self.metadata["render_fps"])
        state = self.vsim.state()
        frames = []
        for i in range(self.num_envs):
            view = SimpleNamespace(sim=_SubSim(self, i, state), track=self.tracks[i])
            frames.append(self._renderer.draw(view))
        return tuple(frames)

    def close_extras(self, **kwargs: Any) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


_NO_GAIT = (np.nan,) * 4  # info["gait"] of a sub-env that did not step


class _Clock:
    """What a stride's observation reads of a gait's clock (``ClockArrays``), sampled every
    ``period`` [s]: samples per stride ``m``, the clock at the samples ``ref`` (m + 1, 2, 1)
    [rad] and its speed ``ref_speed`` (m, 2, 1) [rad/s], as ``sim.stride_trace``; the
    clock extrapolated to the reset ``end_ref`` (2, 1) [rad] and its last speed ``end_speed``,
    as ``BipedSim.poincare_sample``; the observation's gait fields ``gait_row``; the fields
    ``common`` that every trace of the gait shares. Each is made when first read (the
    compiled path reads only ``common``); ``ref_speed`` (m, 2), if given, is the kernel's
    (``rhex_stride_obs``: the same numbers)."""

    def __init__(self, table, gait: Gait, period: float, ref_speed: np.ndarray | None = None):
        self.m = table.sample_ref.shape[0] - 1
        self._table, self._gait, self._period = table, gait, period
        self._speed = ref_speed  # (m, 2), or None: made from the clock when read

    @functools.cached_property
    def ref(self) -> np.ndarray:
        return self._table.sample_ref[:, :, None]

    @functools.cached_property
    def ref_speed(self) -> np.ndarray:
        if self._speed is not None:
            return self._speed[:, :, None]
        return np.subtract(self.ref[1:], self.ref[:-1]) / self._period  # np.diff

    @functools.cached_property
    def end_ref(self) -> np.ndarray:
        return self.ref[-2] + self.ref_speed[-1] * self._period

    @functools.cached_property
    def end_speed(self) -> np.ndarray:
        return self.ref_speed[-1]

    @functools.cached_property
    def gait_row(self) -> np.ndarray:
        g = self._gait
        return np.array([g.period, g.duty, g.sweep, g.offset])

    @functools.cached_property
    def common(self) -> dict:
        """The trace fields (read-only arrays), made on the first trace of the gait."""
        speed = self._speed if self._speed is not None else self.ref_speed[:, :, 0]
        common = {"t": _sample_times(self.m, self._period), "phase": self._table.phase,
                  "ref_angle": self._table.sample_ref[:-1], "ref_speed": speed,
                  "n_valid": self.m, "gait": self._gait.as_array().astype(np.float64)}
        for k in ("phase", "ref_angle", "ref_speed", "gait"):  # shared by the gait's traces
            common[k].setflags(write=False)
        return common


_SAMPLE_TIMES: dict[float, np.ndarray] = {}


def _sample_times(m: int, period: float) -> np.ndarray:
    """A trace's sample times ``np.arange(m) * period`` [s], as ``sim.stride_trace``'s
    (each element the same product), as a read-only view of one array per period."""
    t = _SAMPLE_TIMES.get(period)
    if t is None or len(t) < m:
        t = _SAMPLE_TIMES[period] = np.arange(max(m, 4096)) * period
        t.setflags(write=False)
    return t[:m]


def nan_to_num(a: np.ndarray) -> np.ndarray:
    """``np.nan_to_num(a)`` (its defaults), at a fraction of its cost when ``a`` is finite
    (``a`` itself then: for a caller that copies it)."""
    return a if np.isfinite(a).all() else np.nan_to_num(a)


def _columns(rows: np.ndarray):
    """The sub-envs ``rows`` (ascending) as an index: a slice when they are contiguous (it
    reads faster), else ``rows``."""
    return slice(int(rows[0]), int(rows[-1]) + 1) if rows[-1] - rows[0] + 1 == len(rows) \
        else rows


def finite_or_zero(a: np.ndarray) -> np.ndarray:
    """``np.nan_to_num(a, nan=0, posinf=0, neginf=0)``, at a fraction of its cost on small
    arrays (``a`` itself when it is finite)."""
    return a if np.isfinite(a).all() else np.where(np.isfinite(a), a, 0.0)


def _masked(info: dict, rows: np.ndarray) -> dict:
    """``info`` with every mask (``_key``, also in nested dicts) and-ed with ``rows``."""
    out = {}
    for k, v in info.items():
        if k.startswith("_") and isinstance(v, np.ndarray) and v.dtype == np.bool_:
            out[k] = v & rows
        elif isinstance(v, dict):
            out[k] = _masked(v, rows)
        else:
            out[k] = v
    return out


class _SubSim:
    """What ``render.Renderer`` reads of a sim, for sub-env i."""

    def __init__(self, env: BipedRHexVectorEnv, i: int, state: np.ndarray):
        self._state = SimState(state[0, i].copy(), state[1:, i].copy())
        leg = env.vsim.leg
        self.contacts = tuple(SimpleNamespace(in_contact=bool(leg["inc"][j, i]),
                                              hold_x=float(leg["hx"][j, i])) for j in range(2))

    def state(self) -> SimState:
        return self._state

    def body_x(self) -> float:
        return float(self._state.body[0])


__all__ = ["BipedRHexVectorEnv", "StrideTrace"]
