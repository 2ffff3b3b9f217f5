"""Time ``perceive_scene`` (render, segment, detect, match) on the car's floor scenes.

Development scenes 20-29 (3 objects, the RC car), each scene's first state in the world
``scene_mjcf(scene, "free")``, the floor camera, the default sensor; one warm-up pass over
all scenes (it compiles every padded segment count), then 3 calls per scene, each timed by
wall clock and process CPU time; the render (``render_point_cloud``) is timed on its own.
Run from the repository root of the code to time:
``PYTHONPATH=. python docs/results/floor_band/perception_time.py``.
"""

import subprocess
import time

import mujoco
import numpy as np

from rmpc_jax.perception import perceive_scene, sensor, workspace_camera
from rmpc_jax.scene import initial_qpos, random_scene, scene_mjcf

worlds = []
for seed in range(20, 30):
    s = random_scene(seed, num_objects=3, robot="rccar")
    m = mujoco.MjModel.from_xml_string(scene_mjcf(s, "free"))
    d = mujoco.MjData(m)
    d.qpos[:] = initial_qpos(s, "free")
    mujoco.mj_forward(m, d)
    worlds.append((s, m, d, workspace_camera(s.workspace.x, s.workspace.y)))
rng = np.random.default_rng(0)
for s, m, d, cam in worlds:
    perceive_scene(m, d, cam, rng, s)
wall, cpu, render = [], [], []
for s, m, d, cam in worlds:
    robot = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "robot")
    for _ in range(3):
        t0, c0 = time.perf_counter(), time.process_time()
        perceive_scene(m, d, cam, rng, s)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        t0 = time.perf_counter()
        sensor.render_point_cloud(m, d, cam, rng, sensor.SensorNoise(), (1, 1, 1, 0, 1, 1), robot)
        render.append(time.perf_counter() - t0)
commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
print(f"code {commit or '?'}; {len(wall)} perceive_scene calls on 10 floor scenes")
print(f"perceive_scene wall: mean {1e3 * np.mean(wall):.1f} ms, median {1e3 * np.median(wall):.1f}; "
      f"process CPU mean {1e3 * np.mean(cpu):.1f} ms; of it the render {1e3 * np.median(render):.1f} ms "
      f"(median, wall)")
