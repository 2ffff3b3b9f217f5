"""MJX, imported with its optional-backend notice kept for the one user it concerns.

MuJoCo 3.17's ``mujoco.mjx`` prints "Failed to import warp" to *stdout* when the optional
Warp backend is missing: on stdout it would corrupt the JSON that the command-line tools
print, and on every run that never asks for Warp it is a warning nobody can act on.
:func:`load_mjx` makes that import with its output kept in :func:`import_notice`, which
``compile_scene(impl="warp")`` quotes when Warp is asked for and missing. Importing this
module does nothing; the first :func:`load_mjx` (or the first
``from rmpc_jax.mjx_import import mjx``) imports MJX.
"""

from __future__ import annotations

import contextlib
import io
import sys
from types import ModuleType

_NOTICE: list[str] = []  # what MJX's import printed, once it was imported here


def load_mjx() -> ModuleType:
    """``mujoco.mjx``, imported on the first call with what it prints kept aside."""
    module = sys.modules.get("mujoco.mjx")
    if module is None:
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            from mujoco import mjx as module
        _NOTICE.append(out.getvalue().strip())
    return module


def import_notice() -> str:
    """What importing MJX printed (e.g. why its Warp backend is missing); empty if nothing."""
    load_mjx()
    return "; ".join(line for n in _NOTICE for line in n.splitlines() if line)


def __getattr__(name: str):
    # ``from rmpc_jax.mjx_import import mjx`` (physics.mjx, scene.compile) loads MJX on first use.
    if name == "mjx":
        return load_mjx()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
