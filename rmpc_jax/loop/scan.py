"""The closed-loop episode in the MJX world as one pure function, for ``jit`` and ``vmap``."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from rmpc_jax.loop.log import (
    EpisodeLog,
    planner_nan_count,
    planner_tied_count,
    summarize,
    tied_steps_of,
)
from rmpc_jax.physics.mjx import physics_step
from rmpc_jax.planners import Observation, Planner, SceneParams


def episode_fn(planner: Planner, T: int):
    """The pure episode ``(params, key) -> EpisodeLog`` in the MJX world, one ``lax.while_loop``.

    The world is the planning model itself (``params.model``), stepped ``spec.substeps``
    physics steps per control step until the target reaches the goal or T control steps
    have run. Jit or vmap it, or take it jitted from :func:`rmpc_jax.loop.jit_episode`.

    Success ends the loop, so a solved episode costs its own steps, not T; under ``vmap`` a
    batch runs until its last episode ends. The log keeps the shapes of T steps: after the
    success step the actions are zero and the state repeats the final one (the statistics
    of :func:`~rmpc_jax.loop.log.summarize` stop at the success step). A non-finite state
    (``qpos`` or ``qvel``) ends the loop too: the episode diverged there
    (:mod:`rmpc_jax.loop.log`).
    """
    spec = planner.spec
    oq = spec.oq()

    def run(params: SceneParams, key: jax.Array) -> EpisodeLog:
        state = planner.init(key, params)
        goal, tol = params.arrays.goal, params.arrays.tolerance
        q0 = params.data.qpos

        def cond(carry):
            t, _, _, done, _, _, _ = carry
            return (t < T) & ~done

        def body(carry):
            t, d, state, _, qs, us, ts = carry
            obs = Observation(d.qpos, d.qvel)
            u, state = planner.step(state, obs)
            ctrl = spec.robot.action_to_ctrl(spec.robot_params, u)
            d = physics_step(params.model, d, ctrl, spec.substeps)
            reached = jnp.linalg.norm(d.qpos[oq[0, :2]] - goal) <= tol
            done = reached | ~_finite(d)
            ts = ts.at[t].set(planner_tied_count(state))
            return t + 1, d, state, done, qs.at[t].set(d.qpos), us.at[t].set(u), ts

        qs = jnp.zeros((T,) + q0.shape, q0.dtype)
        us = jnp.zeros((T, 4), q0.dtype)
        ts = jnp.zeros(T, jnp.int32)  # the planner's tied_count after each step
        carry = (jnp.int32(0), params.data, state, jnp.bool_(False), qs, us, ts)
        end, d, state, _, qs, us, ts = jax.lax.while_loop(cond, body, carry)
        # The last state, or a NaN row where it is not finite (its qvel alone, say), which
        # summarize turns into the episode's divergence at that step.
        last = jnp.where(_finite(d), d.qpos, jnp.nan)
        qs = jnp.where((jnp.arange(T) < end - 1)[:, None], qs, last[None])
        qpos = jnp.concatenate([q0[None], qs], axis=0)
        return summarize(qpos, us, goal, tol, oq, planner_nan_count(state),
                         tied=tied_steps_of(ts))  # fmt: skip

    return run


def _finite(d) -> jax.Array:
    """Whether the MJX state ``d`` is finite: every ``qpos`` and ``qvel``."""
    return jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel))
