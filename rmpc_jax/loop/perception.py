"""Perception in the closed loop: the planner sees the scene rebuilt from rendered point clouds.

:func:`perception_hook` makes an ``on_step`` hook for the host-world episode runners
(:func:`rmpc_jax.loop.run_host_episodes`): before every planner step it renders the C
MuJoCo world, recomposes its objects and hands the planner that view instead of the world's
true state.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from rmpc_jax.perception import perceive_scene, workspace_camera
from rmpc_jax.planners import Observation


def perception_hook(compiled, rng: np.random.Generator, true_yaw: bool = False):
    """An ``on_step(world, obs) -> Observation`` that rebuilds the planner's view by perception.

    The robot's own state comes from proprioception (the world's joints); object poses come
    from :func:`rmpc_jax.perception.perceive_scene`, tracked from step to step (each step's
    scene is the next step's template), and object velocities are taken as zero
    (quasi-static pushing). The camera is :func:`rmpc_jax.perception.workspace_camera`: it
    looks at the workspace centre from 0.9 m in front of it and 1.2 m up (the table), backed
    off along that line of sight, with more pixels, until it sees a larger workspace whole
    (the car's floor).

    Args:
      compiled: the planner's compiled scene (its layout and first template).
      rng: generator of the sensor noise (the world's own, so that one seed fixes both).
      true_yaw: hand the planner each object's true yaw with its perceived position (an
        ablation of what the perceived yaw costs); the tracked belief keeps the perceived one.
    """
    ws = compiled.scene.workspace
    camera = workspace_camera(ws.x, ws.y)
    belief = {"scene": compiled.scene}
    oq = compiled.object_qpos

    def on_step(world, obs):
        belief["scene"] = perceive_scene(world.model, world.data, camera, rng, belief["scene"])
        truth = np.asarray(world.planar_qpos(), np.float32)
        q = truth.copy()
        v = np.asarray(world.planar_qvel(), np.float32).copy()
        for k, i in enumerate(compiled.order):
            o = belief["scene"].objects[i]
            q[oq[k]] = (o.x, o.y, truth[oq[k][2]] if true_yaw else o.yaw)
            v[oq[k]] = 0.0
        return Observation(jnp.asarray(q), jnp.asarray(v))

    return on_step
