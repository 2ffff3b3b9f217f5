"""The direct baseline: push the target straight at the goal, ignoring every obstacle.

Recomputed each step: go straight to the pre-push point behind the target on the line
from the goal through the target; once there (within ``align`` of the line and behind the
target), drive along the line toward the goal, correcting the lateral offset.

The plan is a desired velocity of the robot's control point. It reaches the robot through
``accel_to_action`` as the acceleration that attains it in one control step (a P-gain of
``1 / dt`` on the point velocity), so every robot kind applies its own limits and
constraints: the holonomic pusher tracks it exactly (as its velocity command), the RC car
projects it onto the point velocities it can reach (:class:`rmpc_jax.robots.RcCar`).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from rmpc_jax.planners.base import Planner, SceneParams, Spec
from rmpc_jax.vec import clip_norm


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class DirectState:
    """Direct state: key (unused) and params."""

    key: jax.Array
    params: SceneParams


def make(spec: Spec, params0: SceneParams, align: float = 0.02, gain: float = 3.0) -> Planner:
    """Build the direct planner (``gain``: 1/s on the lateral offset while pushing)."""
    rq = spec.rq()
    oq = spec.oq()
    rp = spec.robot_params

    def init(key, params: SceneParams | None = None) -> DirectState:
        return DirectState(key, params0 if params is None else params)

    def step(state: DirectState, obs):
        a = state.params.arrays
        qr, vr = obs.qpos[rq], obs.qvel[rq]
        pos, vel = spec.robot.control_point(qr, vr)
        target = obs.qpos[oq[0, :2]]
        to_goal = a.goal - target
        dist = jnp.linalg.norm(to_goal)
        u = to_goal / jnp.maximum(dist, 1e-6)
        n = jnp.stack([-u[1], u[0]])
        standoff = a.radii[0] + a.robot_radius
        pre = target - u * standoff
        rel = pos - target
        lateral = jnp.dot(rel, n)
        behind = (jnp.dot(rel, u) < 0.0) & (jnp.abs(lateral) < align + 0.5 * a.radii[0])
        vmax = rp.max_speed
        go = pre - pos
        v_go = vmax * go / jnp.maximum(jnp.linalg.norm(go), 0.05)
        v_push = vmax * jnp.minimum(1.0, dist / 0.1) * u - gain * lateral * n
        v_des = clip_norm(jnp.where(behind, v_push, v_go), vmax)
        accel = (v_des - vel) / spec.dt
        action = spec.robot.accel_to_action(rp, vr, accel, spec.dt, qpos_r=qr)
        return action, state

    return Planner(init, step, spec)
