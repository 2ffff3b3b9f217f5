"""The planar planning model at longer physics timesteps, against the 3D world and itself.

    python docs/results/bench/timestep_push.py > docs/results/bench/timestep_push.txt

Issue 34, lever 1 (a measurement; nothing is adopted): the pusher's study step is 70-75 %
C MuJoCo stepping, 5 substeps of 0.02 s per 0.1 s control step. Would 4 of 0.025 s, 3 of
1/30 s or 2 of 0.05 s push alike? One object, the pusher 0.2 m behind it driven open loop at
a constant velocity for 2 s, in the free 3D world (its own timestep) and in the planar model
with its timestep set to each value (the contact time constant stays 0.04 s, which MuJoCo
raises to two timesteps where that is more). Printed: the planar model's end pose minus the
3D world's (m, m, rad) and the C step's time (one thread, noisy).
"""

import time

import mujoco
import numpy as np

from rmpc_jax.scene import Scene
from rmpc_jax.scene.mjcf import initial_qpos, scene_mjcf

TIMESTEPS = (0.02, 0.025, 1 / 30, 0.05)
CASES = (
    ("cracker_box", (0.25, 0.0)), ("sugar_box", (0.25, 0.0)), ("master_chef_can", (0.25, 0.0)),
    ("cracker_box", (0.25, 0.08)), ("sugar_box", (0.25, -0.08)), ("cracker_box", (0.15, 0.15)),
)  # fmt: skip


def one_object(category: str) -> Scene:
    """The object at the origin, the pusher 0.2 m behind it along -x."""
    return Scene.from_dict({
        "version": 1, "workspace": {"x": [-0.6, 0.6], "y": [-0.45, 0.45]},
        "robot": {"kind": "pusher", "x": -0.2, "y": 0.0, "yaw": 0.0},
        "objects": [{"category": category, "x": 0.0, "y": 0.0, "yaw": 0.0}],
        "target": 0, "goal": {"x": 0.4, "y": 0.0, "tolerance": 0.05},
    })  # fmt: skip


def push(scene: Scene, world: str, vel, timestep: float | None = None, seconds: float = 2.0):
    """``(x, y, yaw)`` of the object after the push, and the time of one step in us."""
    m = mujoco.MjModel.from_xml_string(scene_mjcf(scene, world))
    if timestep is not None:
        m.opt.timestep = timestep
    d = mujoco.MjData(m)
    d.qpos[:] = initial_qpos(scene, world)
    d.ctrl[:] = vel
    mujoco.mj_forward(m, d)
    n = int(round(seconds / m.opt.timestep))
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(m, d)
    us = (time.perf_counter() - t0) / n * 1e6
    if world == "planar":
        return d.qpos[2:5].copy(), us
    w, x, y, z = d.qpos[5:9]
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([d.qpos[2], d.qpos[3], yaw]), us


def main():
    """Print one row per case and timestep."""
    print(f"{'object, pusher velocity (m/s)':36s} {'dt (s)':>7s} {'dx':>8s} {'dy':>8s} "
          f"{'dyaw':>8s} {'us/step':>8s}")  # fmt: skip
    for category, vel in CASES:
        scene = one_object(category)
        free, _ = push(scene, "free", vel)
        for dt in TIMESTEPS:
            planar, us = push(scene, "planar", vel, dt)
            e = planar - free
            print(f"{category + ' ' + str(vel):36s} {dt:7.4f} {e[0]:8.4f} {e[1]:8.4f} {e[2]:8.4f} "
                  f"{us:8.1f}")  # fmt: skip


if __name__ == "__main__":
    main()
