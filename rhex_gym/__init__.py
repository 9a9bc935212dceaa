"""rhex_gym: the Biped RHex of Komsuoglu (2010) in pymunk, as a Gymnasium environment.

Importing the package registers ``BipedRHex-v0``; ``gym.make("rhex_gym:BipedRHex-v0")`` works
without a prior import.
"""

from gymnasium.envs.registration import register, registry

from .gait import Gait
from .gaits import GAIT_LIBRARY
from .params import RobotParams, SimParams
from .track import Segment, Track, load_track_toml, random_track, table1_track, uniform_track

__all__ = ["Gait", "GAIT_LIBRARY", "RobotParams", "SimParams", "Segment", "Track",
           "load_track_toml", "random_track", "table1_track", "uniform_track", "BipedRHexEnv"]

MAX_EPISODE_STEPS = 1000  # strides

if "BipedRHex-v0" not in registry:
    register(id="BipedRHex-v0", entry_point="rhex_gym.env:BipedRHexEnv",
             max_episode_steps=MAX_EPISODE_STEPS)


def __getattr__(name):
    if name == "BipedRHexEnv":
        from .env import BipedRHexEnv

        return BipedRHexEnv
    raise AttributeError(name)
