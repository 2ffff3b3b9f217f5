"""Host worlds (kept for old imports): the names now live in :mod:`rmpc_jax.loop.host`."""

from rmpc_jax.loop.host import PERTURBATION, POS_NOISE, YAW_NOISE, PerturbedWorld
from rmpc_jax.loop.observation import Observation

__all__ = ["PERTURBATION", "POS_NOISE", "YAW_NOISE", "Observation", "PerturbedWorld"]
