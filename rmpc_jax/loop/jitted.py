"""The closed loop's jitted functions: the one place the library jits, once per planner.

The runners of :mod:`rmpc_jax.loop` take their compiled functions from here unless the
caller passes its own. ``jax.jit`` wraps each function on first use, and the wrappers are
kept with their planner in a small LRU cache (:data:`MAX_PLANNERS` planners, the most
recently used), so every scene of a template, which shares one planner, reuses one
executable call after call.

Nothing here picks a device. ``init`` is jitted and called with the scene's params, so
the state lands where the params are (``mjx.put_model`` commits them to the default
device), which is also where ``step`` returns it; the state's placement then does not
change between the first and the second ``step``, and the second does not compile again.
An eager ``planner.init(key)`` gives a state that mixes committed and uncommitted arrays:
a jitted ``step`` compiles once for it and once more for its own committed output.
"""

from __future__ import annotations

import functools
from typing import Callable, NamedTuple

import jax

from rmpc_jax.loop.scan import episode_fn
from rmpc_jax.physics.mjx import physics_step
from rmpc_jax.planners import Planner

MAX_PLANNERS = 8  # planners whose jitted functions are kept (least recently used go first)


class JittedPlanner(NamedTuple):
    """A planner's functions under ``jax.jit`` (S: scenes of one template in a batch).

    Attributes:
      init: ``(key (2,), params) -> state``.
      step: ``(state, obs) -> (action (4,), state)``.
      batched_init: ``(keys (S, 2), params with a leading S axis) -> states``.
      batched_step: ``(states, obs with a leading S axis) -> (actions (S, 4), states)``.
      to_ctrl: ``actions (S, 4) -> ctrl (S, nu)``, the robot kind's actuator mapping.
    """

    init: Callable
    step: Callable
    batched_init: Callable
    batched_step: Callable
    to_ctrl: Callable


@functools.lru_cache(maxsize=MAX_PLANNERS)
def jit_planner(planner: Planner) -> JittedPlanner:
    """The jitted functions of ``planner``, the same objects on every call for one planner."""
    spec = planner.spec
    return JittedPlanner(
        init=jax.jit(planner.init),
        step=jax.jit(planner.step),
        batched_init=jax.jit(jax.vmap(planner.init)),
        batched_step=jax.jit(jax.vmap(planner.step)),
        to_ctrl=jax.jit(jax.vmap(lambda u: spec.robot.action_to_ctrl(spec.robot_params, u))),
    )


@functools.lru_cache(maxsize=MAX_PLANNERS)
def jit_episode(planner: Planner, T: int, batched: bool = False) -> Callable:
    """The jitted MJX episode :func:`~rmpc_jax.loop.episode_fn` ``(params, key) -> EpisodeLog``.

    ``batched``: ``jax.vmap`` over S scenes, ``(params with a leading S axis, keys (S, 2))``.
    """
    fn = episode_fn(planner, T)
    return jax.jit(jax.vmap(fn) if batched else fn)


@functools.cache
def jit_physics() -> Callable:
    """``physics_step(model, data, ctrl, substeps)`` under ``jax.jit`` (``substeps`` static)."""
    return jax.jit(physics_step, static_argnums=3)
