"""MJX physics for the look-ahead and the MJX world: ``backend="mjx"``, the default.

:func:`physics_step` is the :data:`~rmpc_jax.physics.rollout.PhysicsStep` that the other
engines (:mod:`rmpc_jax.physics.c`, :mod:`rmpc_jax.physics.warp`) stand in for; the MJX
world of the closed loop (:mod:`rmpc_jax.loop`) steps with it too.
"""

from __future__ import annotations

from typing import Any

import jax

from rmpc_jax.mjx_import import mjx


def mjx_step(model: Any, data: Any) -> Any:
    """One ``mjx.step``, with implicit rank promotion allowed for MJX's internals only.

    The rest of the package runs under ``jax_numpy_rank_promotion="raise"``.
    """
    with jax.numpy_rank_promotion("allow"):
        return mjx.step(model, data)


def physics_step(model: Any, data: Any, ctrl: jax.Array, substeps: int):
    """Apply ``ctrl`` and advance ``substeps`` MJX steps."""
    data = data.replace(ctrl=ctrl)
    return jax.lax.fori_loop(0, substeps, lambda _, d: mjx_step(model, d), data)
