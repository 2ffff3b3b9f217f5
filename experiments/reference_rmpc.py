"""The sequential NumPy reference RMPC, now :mod:`rmpc_jax.reference` (re-exported here)."""

from rmpc_jax.reference import *  # noqa: F403
from rmpc_jax.reference import __all__  # noqa: F401
