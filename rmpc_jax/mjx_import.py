"""MJX, imported with its optional-backend notice kept off stdout.

MuJoCo 3.17's ``mujoco.mjx`` prints "Failed to import warp" to *stdout* when the optional
Warp backend is missing (only the JAX backend is used here); on stdout it would corrupt the
JSON that the command-line tools print. :func:`load_mjx` makes that import with stdout sent
to stderr. Importing this module does nothing; the first :func:`load_mjx` (or the first
``from rmpc_jax.mjx_import import mjx``) imports MJX.
"""

from __future__ import annotations

import contextlib
import sys
from types import ModuleType


def load_mjx() -> ModuleType:
    """``mujoco.mjx``, imported on the first call with its stdout sent to stderr."""
    module = sys.modules.get("mujoco.mjx")
    if module is None:
        with contextlib.redirect_stdout(sys.stderr):
            from mujoco import mjx as module
    return module


def __getattr__(name: str):
    # ``from rmpc_jax.mjx_import import mjx`` (rollout, scene.compile) loads MJX on first use.
    if name == "mjx":
        return load_mjx()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
