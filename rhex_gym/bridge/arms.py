"""The arms of the gait-adaptation experiment: how an observation is built for the policy.

- ``proprio``: the plain proprioceptive observation;
- ``history``: the last HISTORY observations stacked (implicit inference of the ground);
- ``label``: plus the static terrain label (TerrainLabelObservation, shipped all-grounds table);
- ``label-dynamic``: plus the label of the dynamic classifier (table built while walking);
- ``oracle``: plus the true ground properties under the body (``privileged=True``);
- ``oracle-preview``: plus those of the ground PREVIEW ahead too (``privileged_preview``): a
  look-ahead sensor, which no proprioceptive label can be. The per-ground best gait of
  ``gait_sweep.py`` needs that preview; without it, it bogs down at the first sand.
"""

from __future__ import annotations

import gymnasium as gym
from gymnasium.wrappers import FlattenObservation, FrameStackObservation

import rhex_gym  # noqa: F401
from rhex_gym.world.gaits import V1_GAITS
from wrappers import TerrainLabelObservation

ARMS = ("proprio", "history", "label", "label-dynamic", "oracle", "oracle-preview")
HISTORY = 4  # strides
PREVIEW = 0.6  # [m], gait_sweep.LOOKAHEAD: the per-ground best's switching distance
ENV_ID = "rhex_gym:BipedRHex-v2"
# The study's action set: BipedRHex-v1's nine gaits, which every stored policy was trained
# with (a gait's index is the same in v1 and v2). ``gaits=`` in the env arguments takes others.
STUDY_GAITS = tuple(V1_GAITS)


def arm_preview(arm: str) -> float:
    """The look-ahead [m] an arm's env is given (0: none)."""
    return PREVIEW if arm == "oracle-preview" else 0.0


def check_arm(arm: str) -> None:
    if arm not in ARMS:
        raise ValueError(f"arm must be one of {list(ARMS)}, got {arm!r}")


def make_vec_arm(arm: str, num_envs: int, track: str | None = "random", label_table=None,
                 **env_kwargs):
    """The arm's observation over the native vector env (``num_envs`` sub-envs): the same
    observation as ``make_env``'s, sub-env by sub-env. ``track=None`` with ``tracks=[...]``
    (one per sub-env) in ``env_kwargs``; ``label_table``: the label arm's table (None: the
    shipped one)."""
    from wrappers.gym.vector_history import VectorHistoryObservation
    from wrappers.gym.vector_observation import VectorTerrainLabelObservation

    check_arm(arm)
    if track is not None:
        env_kwargs["track"] = track
    env_kwargs.setdefault("gaits", list(STUDY_GAITS))
    env = gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point",
                       privileged=arm.startswith("oracle"),
                       privileged_preview=arm_preview(arm), **env_kwargs)
    if arm == "history":
        env = VectorHistoryObservation(env, HISTORY)
    elif arm == "label":
        env = VectorTerrainLabelObservation(env, mode="static", table=label_table)
    elif arm == "label-dynamic":
        env = VectorTerrainLabelObservation(env, mode="dynamic")
    return env


def make_env(arm: str, track: str = "random", **env_kwargs) -> gym.Env:
    """One env of an arm (``STUDY_GAITS`` unless ``gaits`` is given; ``track`` as for
    BipedRHex-v2)."""
    check_arm(arm)
    env_kwargs.setdefault("gaits", list(STUDY_GAITS))
    env = gym.make(ENV_ID, track=track, privileged=arm.startswith("oracle"),
                   privileged_preview=arm_preview(arm), **env_kwargs)
    if arm == "history":
        env = FlattenObservation(FrameStackObservation(env, HISTORY))
    elif arm == "label":
        env = TerrainLabelObservation(env, mode="static")
    elif arm == "label-dynamic":
        env = TerrainLabelObservation(env, mode="dynamic")
    return env
