"""The RC car pushes a box while steering: planar model (both table frictions) vs the 3D world.

The car starts 0.45 m behind a 0.08 x 0.12 x 0.08 m box (0.2 kg default mass, friction 0.5),
drives straight at v for 1.2 s (contact at ~0.9 s), then holds the steering angle delta for
2.8 s more (C MuJoCo, world version 2). Printed at the end: the box in the car's frame
(ahead, lateral: the bumper is 0.19 m wide, so |lateral| < 0.095 m keeps the box on it;
relative yaw) and the box's world pose.

Run from the repository root: .venv/bin/python docs/results/world_v2/car_bumper.py
"""

import sys

import mujoco
import numpy as np

sys.path.insert(0, ".")
from rmpc_jax.scene import Scene, initial_qpos, scene_mjcf  # noqa: E402


def scene() -> Scene:
    box = {"category": "box", "size": [0.08, 0.12, 0.08], "x": 0.0, "y": 0.0}
    return Scene.from_dict({
        "version": 1, "workspace": {"x": [-0.9, 2.0], "y": [-1.5, 1.5]},
        "robot": {"kind": "rccar", "x": -0.45, "y": 0.0, "yaw": 0.0}, "objects": [box],
        "target": 0, "goal": {"x": 1.0, "y": 0.0, "tolerance": 0.05},
    })  # fmt: skip


def run(world, friction, v, delta, seconds=4.0, straight=1.2, wheelbase=0.26):
    s = scene()
    m = mujoco.MjModel.from_xml_string(scene_mjcf(s, world, table_friction=friction))
    d = mujoco.MjData(m)
    d.qpos[:] = initial_qpos(s, world)
    mujoco.mj_forward(m, d)
    for i in range(int(round(seconds / m.opt.timestep))):
        steer = 0.0 if i * m.opt.timestep < straight else delta
        d.ctrl[:] = (v, 0.0, v * np.tan(steer) / wheelbase)
        mujoco.mj_step(m, d)
    car = d.qpos[:3].copy()
    if world == "planar":
        box = d.qpos[3:6].copy()
    else:
        w, x, y, z = d.qpos[6:10]
        box = np.array([d.qpos[3], d.qpos[4], np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))])
    c, sn = np.cos(car[2]), np.sin(car[2])
    rel = box[:2] - car[:2]
    local = (c * rel[0] + sn * rel[1], -sn * rel[0] + c * rel[1], (box[2] - car[2] + np.pi) % (2 * np.pi) - np.pi)
    return np.array(local), box


print("v, delta | model | box in car frame (ahead, lateral, rel. yaw) | box world pose")
for v, delta in ((0.3, 0.0), (0.3, 0.1), (0.3, 0.2), (0.3, -0.3), (0.5, 0.2)):
    for label, world, friction in (("planar axes", "planar", "axes"),
                                   ("planar isotropic", "planar", "isotropic"),
                                   ("free 3D", "free", "axes")):  # fmt: skip
        local, box = run(world, friction, v, delta)
        print(f"{v:.1f}, {delta:+.1f} | {label:16s} | {np.round(local, 3)} | {np.round(box, 3)}")
