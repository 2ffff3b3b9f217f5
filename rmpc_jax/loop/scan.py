"""The closed-loop episode in the MJX world as one pure function, for ``jit`` and ``vmap``."""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp

from rmpc_jax.loop.log import EpisodeLog, planner_nan_count, summarize
from rmpc_jax.loop.observation import Observation
from rmpc_jax.rollout import physics_step

if TYPE_CHECKING:  # the planners import this package's Observation
    from rmpc_jax.planners.base import Planner, SceneParams


def episode_fn(planner: Planner, T: int):
    """The pure episode ``(params, key) -> EpisodeLog`` in the MJX world, one ``lax.scan``.

    The world is the planning model itself (``params.model``), stepped ``spec.substeps``
    physics steps per control step for T control steps. Jit or vmap it, or take it jitted
    from :func:`rmpc_jax.loop.jit_episode`.
    """
    spec = planner.spec
    oq = spec.oq()

    def run(params: SceneParams, key: jax.Array) -> EpisodeLog:
        state = planner.init(key, params)
        goal, tol = params.arrays.goal, params.arrays.tolerance

        def body(carry, _):
            d, state, done = carry
            obs = Observation(d.qpos, d.qvel)
            u, state = planner.step(state, obs)
            u = jnp.where(done, jnp.zeros_like(u), u)
            ctrl = spec.robot.action_to_ctrl(spec.robot_params, u)
            d = physics_step(params.model, d, ctrl, spec.substeps)
            reached = jnp.linalg.norm(d.qpos[oq[0, :2]] - goal) <= tol
            return (d, state, done | reached), (d.qpos, u)

        (_, state, _), (qs, us) = jax.lax.scan(
            body, (params.data, state, jnp.bool_(False)), None, length=T
        )
        qpos = jnp.concatenate([params.data.qpos[None], qs], axis=0)
        return summarize(qpos, us, goal, tol, oq, planner_nan_count(state))

    return run
