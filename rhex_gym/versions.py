"""The entry points of ``BipedRHex-v1``: the env with the first nine library gaits
(``gaits.V1_GAITS``), the action space of the policies stored in ``results/``.

``gaits=None`` (or no ``gaits``) means v1's nine here, not the whole library, so that
``gym.make("rhex_gym:BipedRHex-v1", gaits=None)`` is v1 too. Gymnasium warns at every make
that v1 is out of date: it is kept, not deprecated, for those policies.
"""

from __future__ import annotations

from typing import Any

from .env import BipedRHexEnv
from .world.gaits import V1_GAITS


def _v1(kwargs: dict[str, Any]) -> dict[str, Any]:
    if kwargs.get("gaits") is None:
        kwargs = {**kwargs, "gaits": list(V1_GAITS)}
    return kwargs


def v1_env(**kwargs: Any):
    """``BipedRHexEnv`` with v1's gaits unless ``gaits`` names others."""
    return BipedRHexEnv(**_v1(kwargs))


def v1_vector_env(**kwargs: Any):
    """``BipedRHexVectorEnv`` with v1's gaits unless ``gaits`` names others."""
    from .vector_env import BipedRHexVectorEnv

    return BipedRHexVectorEnv(**_v1(kwargs))


v1_env.metadata = BipedRHexEnv.metadata  # what gym.make reads: the render modes
