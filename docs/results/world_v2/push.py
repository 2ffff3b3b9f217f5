"""The same open-loop 2 s pusher push at (0.25, 0) and (0.25, 0.06) m/s in the planar model
(C MuJoCo; MJX agrees to 2 mm) and in the free 3D world: the target's (x, y, yaw) at the end.

Run from the repository root: .venv/bin/python docs/results/world_v2/push.py
"""
import sys, numpy as np, mujoco
sys.path.insert(0, ".")
from rmpc_jax.scene.schema import Scene
from rmpc_jax.scene.mjcf import initial_qpos, scene_mjcf
def scene(cat, mu=None, kind="pusher"):
    o = {"category": cat, "x": 0.0, "y": 0.0, "yaw": 0.0}
    if mu is not None: o["friction"] = mu
    return Scene.from_dict({"version": 1, "workspace": {"x": [-0.6, 0.6], "y": [-0.45, 0.45]},
        "robot": {"kind": kind, "x": -0.2, "y": 0.0, "yaw": 0.0},
        "objects": [o], "target": 0, "goal": {"x": 0.4, "y": 0.0, "tolerance": 0.05}})
def run(s, world, vel, secs=2.0):
    m = mujoco.MjModel.from_xml_string(scene_mjcf(s, world)); d = mujoco.MjData(m)
    d.qpos[:] = initial_qpos(s, world); mujoco.mj_forward(m, d)
    for _ in range(int(round(secs / m.opt.timestep))):
        d.ctrl[:] = vel; mujoco.mj_step(m, d)
    q = d.qpos
    if world == "planar": return q[2:5].copy()
    w, x, y, z = q[5:9]
    return np.array([q[2], q[3], np.arctan2(2*(w*z+x*y), 1-2*(y*y+z*z))])
for cat in ("cracker_box", "master_chef_can", "mustard_bottle", "sugar_box"):
  for mu in (None, 0.3, 0.8):
    s = scene(cat, mu)
    for vel in ((0.25, 0.0), (0.25, 0.06)):
        print(f"{cat:16s} mu={mu} v={vel}: planar {np.round(run(s,'planar',vel),3)}  free {np.round(run(s,'free',vel),3)}")
