"""Planners: RMPC and its baselines, each an ``(init, step)`` pair built by :func:`make_planner`.

Methods: ``rmpc`` (sampled RMPflow weights + MJX look-ahead), ``rmp`` (fixed weights),
``mpc`` (sampled command sequences + the same look-ahead), ``open_loop`` (MPC once over the
whole episode, replayed blindly) and ``direct`` (straight push, obstacles ignored).
"""

from __future__ import annotations

import jax

from rmpc_jax.planners import direct, fixed, mpc, rmpc
from rmpc_jax.planners.base import (
    Observation,
    Planner,
    SceneParams,
    Spec,
    make_spec,
    observe,
    scene_params,
)
from rmpc_jax.rollout import DEFAULT_SUBSTEPS

METHODS = ("rmpc", "rmp", "mpc", "open_loop", "direct")

_BUILDERS = {
    "rmpc": rmpc.make,
    "rmp": fixed.make,
    "mpc": mpc.make_mpc,
    "open_loop": mpc.make_open_loop,
    "direct": direct.make,
}

__all__ = [
    "METHODS",
    "Observation",
    "Planner",
    "SceneParams",
    "Spec",
    "make_planner",
    "make_spec",
    "observe",
    "scene_params",
]


def make_planner(compiled, method: str, substeps: int = DEFAULT_SUBSTEPS,
                 pose_approach: bool = False, **config) -> Planner:
    """Build planner ``method`` for a compiled scene's template.

    Args:
      compiled: a :class:`rmpc_jax.scene.CompiledScene`; its params are the default for
        ``init``; other scenes of the same template pass theirs to ``init(key, params)``.
      method: one of :data:`METHODS`.
      substeps: physics steps per control step.
      pose_approach: the RC car approaches along Reeds–Shepp paths (:class:`Spec`).
      **config: method settings, e.g. ``samples`` (K) and ``horizon`` (H) for ``rmpc``.

    Returns:
      A :class:`Planner` ``(init, step, spec)``.
    """
    if method not in _BUILDERS:
        raise ValueError(f"method: unknown {method!r}; known: {', '.join(METHODS)}")
    spec = make_spec(compiled, substeps, pose_approach)
    try:
        planner = _BUILDERS[method](spec, scene_params(compiled), **config)
    except TypeError as e:  # an unknown keyword: name it for the user
        raise ValueError(f"config: {e}") from None
    return planner._replace(init=_committed(planner.init))


def _committed(init):
    """Wrap ``init`` so that, called eagerly, it returns a state committed to a device.

    ``jax.jit(step)`` returns committed arrays; an uncommitted initial state would make the
    second call compile a second executable. Inside a trace (a jitted or vmapped episode)
    the state is returned untouched, so sharding is left to the caller.
    """

    def wrapped(key, params=None):
        state = init(key, params)
        leaves = jax.tree_util.tree_leaves(state)
        if leaves and not any(isinstance(x, jax.core.Tracer) for x in leaves):
            state = jax.device_put(state, jax.devices()[0])
        return state

    return wrapped
