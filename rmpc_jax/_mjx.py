"""MJX, imported quietly.

MuJoCo 3.17's ``mujoco.mjx`` prints "Failed to import warp" to *stdout* when the optional
Warp backend is not installed (we use the JAX backend only). That would corrupt the JSON
that our command-line tools print, so the one import is made with stdout captured.
"""

import contextlib
import io

with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx  # noqa: F401
    from mujoco.mjx._src import collision_driver  # noqa: F401
