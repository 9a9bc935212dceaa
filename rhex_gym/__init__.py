"""rhex_gym: the Biped RHex of Komsuoglu (2010) in pymunk, as a Gymnasium environment.

Importing the package registers ``BipedRHex-v2`` and ``BipedRHex-v1``;
``gym.make("rhex_gym:BipedRHex-v2")`` works without a prior import, and
``gym.make_vec("rhex_gym:BipedRHex-v2", num_envs=N, vectorization_mode="vector_entry_point")``
gives the native vector env (``vector_env.BipedRHexVectorEnv``). The two versions differ only
in their gait library: v2 offers all twelve gaits of ``gaits.GAIT_LIBRARY``, v1 the first nine
(``gaits.V1_GAITS``, the action space its stored policies were trained with); a gait's index
is the same in both. (v0, whose sand and mud ended an episode at a 5 cm footprint, is gone.)
"""

from importlib.metadata import PackageNotFoundError, version

from gymnasium.envs.registration import register, registry

from .world.gait import Gait
from .world.gaits import GAIT_LIBRARY
from .world.params import RobotParams, SimParams
from .world.track import Segment, Track, load_track_toml, random_track, table1_track, uniform_track

__all__ = ["__version__", "Gait", "GAIT_LIBRARY", "RobotParams", "SimParams", "Segment", "Track",
           "load_track_toml", "random_track", "table1_track", "uniform_track", "BipedRHexEnv",
           "BipedRHexVectorEnv"]

try:
    __version__ = version("rhex_gym")
except PackageNotFoundError:  # pragma: no cover - run from a source tree, not installed
    __version__ = "0+unknown"

MAX_EPISODE_STEPS = 1000  # strides

ENV_ID = "BipedRHex-v2"
V1_ENV_ID = "BipedRHex-v1"

for _id, _module in ((ENV_ID, ("env:BipedRHexEnv", "vector_env:BipedRHexVectorEnv")),
                    (V1_ENV_ID, ("versions:v1_env", "versions:v1_vector_env"))):
    if _id not in registry:
        register(id=_id, entry_point=f"rhex_gym.{_module[0]}",
                 vector_entry_point=f"rhex_gym.{_module[1]}",
                 max_episode_steps=MAX_EPISODE_STEPS)


def __getattr__(name):
    if name == "BipedRHexEnv":
        from .env import BipedRHexEnv

        return BipedRHexEnv
    if name == "BipedRHexVectorEnv":
        from .vector_env import BipedRHexVectorEnv

        return BipedRHexVectorEnv
    raise AttributeError(name)
