"""The reference look-ahead: K samples one after another, C MuJoCo ``mj_step`` in Python loops.

Shapes: K samples, H horizon, W weights.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from rmpc_jax import rmp, vec
from rmpc_jax.reference.field import rmp_accel


def _np_clip_norm(v, max_norm):
    """NumPy :func:`rmpc_jax.vec.clip_norm` (float64)."""
    n = math.sqrt(float(v @ v) + vec.TINY)
    return v * min(1.0, max_norm / n)


def _reward(prev, cur, goal, radii):
    """NumPy :func:`rmpc_jax.physics.rollout.reward`."""
    d_prev = np.linalg.norm(prev[0, :2] - goal)
    d_cur = np.linalg.norm(cur[0, :2] - goal)
    delta = cur[1:] - prev[1:]
    dyaw = np.arctan2(np.sin(delta[:, 2]), np.cos(delta[:, 2]))
    disp = np.stack([delta[:, 0], delta[:, 1], radii[1:] * dyaw], axis=-1)
    return (d_prev - d_cur) - float(np.sum(np.sqrt(np.sum(disp * disp, -1) + 1e-12) - 1e-6))


def lookahead(compiled, qpos, qvel, weights, horizon: int, substeps: int, gamma: float = 0.95):
    """Sequential RMPC look-ahead of K weight vectors; the pusher robot only.

    For each sample: reset an ``MjData`` to ``(qpos, qvel)``, then for each of the H control
    steps evaluate :func:`rmp_accel`, map it to the pusher's velocity command like
    ``Pusher.accel_to_action`` and run ``substeps`` ``mujoco.mj_step`` calls, then the reward.

    Args:
      compiled: a :class:`rmpc_jax.scene.CompiledScene`.
      qpos: (nq,) start joint positions.
      qvel: (nv,) start joint velocities.
      weights: (K, W).
      horizon: H.
      substeps: physics steps per control step.
      gamma: discount.

    Returns:
      (K,) discounted returns.
    """
    m = compiled.mj_model
    d = mujoco.MjData(m)
    rp = compiled.robot_params
    rq, oq = np.asarray(compiled.robot_qpos), np.asarray(compiled.object_qpos)
    arrays = compiled.arrays
    shapes = np.asarray(arrays.shapes, np.float64)
    radii = np.asarray(arrays.radii, np.float64)
    goal = np.asarray(arrays.goal, np.float64)
    radius = float(arrays.robot_radius)
    half = np.asarray(arrays.robot_half, np.float64)
    yaw = float(arrays.robot_yaw)  # the pusher's footprint never turns
    dt = substeps * m.opt.timestep
    disc = gamma ** np.arange(horizon)
    returns = np.zeros(len(weights))
    for k in range(len(weights)):
        mujoco.mj_resetData(m, d)
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        prev = d.qpos[oq].copy()
        ret = 0.0
        for t in range(horizon):
            objs = d.qpos[oq]
            robot = rmp.RobotState(d.qpos[rq].copy(), d.qvel[rq].copy(), radius, half, yaw,
                                   faces=compiled.robot.FIXED_FACES)  # fmt: skip
            scene = rmp.SceneState(objs[0], shapes[0], objs[1:], shapes[1:], goal)
            a = _np_clip_norm(rmp_accel(robot, scene, weights[k]), rp.max_accel)
            d.ctrl[:] = _np_clip_norm(d.qvel[rq] + a * dt, rp.max_speed)
            for _ in range(substeps):
                mujoco.mj_step(m, d)
            cur = d.qpos[oq].copy()
            ret += disc[t] * _reward(prev, cur, goal, radii)
            prev = cur
        returns[k] = ret
    return returns
