"""The look-ahead's physics engine by name: one dispatcher, as MJX dispatches ``step`` on ``impl``.

A planner's ``backend`` is ``"mjx"`` (:func:`rmpc_jax.physics.mjx.physics_step`), ``"c"``
(:class:`rmpc_jax.physics.c.CPhysics`: C MuJoCo on a thread pool) or ``"warp"``
(:class:`rmpc_jax.physics.warp.WarpPhysics`: MuJoCo Warp, data resident on the GPU); each
is a :data:`~rmpc_jax.physics.rollout.PhysicsStep`. :func:`fastest_backend` is the
studies' ``--backend auto``.
"""

from __future__ import annotations

from typing import Any

import jax

from rmpc_jax.constants import PHYSICS_BACKENDS as BACKENDS
from rmpc_jax.physics.c import CPhysics
from rmpc_jax.physics.mjx import physics_step
from rmpc_jax.physics.rollout import PhysicsStep


def physics_backend(backend: str, mj_model: Any = None, model: Any = None,
                    nthread: int = 0) -> PhysicsStep:  # fmt: skip
    """The look-ahead's :data:`~rmpc_jax.physics.rollout.PhysicsStep` for a planner's ``backend``.

    Args:
      backend: ``"mjx"`` (:func:`rmpc_jax.physics.mjx.physics_step`), ``"c"``
        (:class:`~rmpc_jax.physics.c.CPhysics`) or ``"warp"``
        (:class:`~rmpc_jax.physics.warp.WarpPhysics`, which needs ``model``).
      mj_model: for ``"c"`` and ``"warp"``, the ``mujoco.MjModel`` the look-ahead's
        ``mjx.Model`` was put from (``compiled.mj_model``; with ``compile_scene(prune_obstacle_pairs=True)``, the
        pruned one).
      model: the look-ahead's ``mjx.Model``, checked against ``mj_model`` now (optional).
      nthread: C MuJoCo threads (0: ``CPhysics``'s default, OMP_NUM_THREADS or one per core).

    Raises:
      ValueError: an unknown backend, a missing or mismatched ``mj_model``.
    """
    if backend == "mjx":
        if mj_model is not None:
            raise ValueError("mj_model: only for backend='c'")
        return physics_step
    if backend == "c":
        if mj_model is None:
            raise ValueError(
                "backend: 'c' steps C MuJoCo and needs the look-ahead's MjModel: pass "
                "mj_model=compiled.mj_model"
            )
        physics = CPhysics(mj_model, nthread)
        if model is not None:
            physics.layout(model)
        return physics
    if backend == "warp":  # MuJoCo Warp with resident data (rmpc_jax.physics.warp)
        if mj_model is None or model is None:
            raise ValueError("backend: 'warp' needs the look-ahead's MjModel and mjx.Model: pass "
                             "mj_model=compiled.mj_model and model")  # fmt: skip
        from rmpc_jax.physics.warp import WarpPhysics

        return WarpPhysics(mj_model, model)
    raise ValueError(f"backend: unknown {backend!r}; known: {', '.join(BACKENDS)}")


def fastest_backend() -> tuple[str, str]:
    """``(backend, why)``: the fastest look-ahead physics installed on this host.

    ``"warp"`` where JAX and Warp see an NVIDIA GPU and ``warp-lang`` is installed, else
    ``"mjx"`` on an accelerator and ``"c"`` on a CPU host (docs/benchmarks.md).
    """
    from rmpc_jax.physics import warp

    platform = jax.default_backend()
    if warp.gpu_available():
        return "warp", "a GPU with warp-lang installed"
    if platform != "cpu":
        why = "warp-lang is not installed" if not warp.available() else "Warp sees no GPU"
        return "mjx", f"a {platform} device, but {why}"
    return "c", "JAX runs on the CPU"
