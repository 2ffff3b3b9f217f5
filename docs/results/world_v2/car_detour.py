"""The car's detour layouts of tests/test_rccar.py (free, can 7 cm off the line, can on the
line 0.45 m ahead with the goal 0.9 m ahead) under each table friction of the planar model
(the ideal MJX world is the planning model, so the world's friction changes too).

Usage: python detour.py FRICTION NAME:samples=16,horizon=12[,search=cem,iterations=3,backend=c] --steps T
One batched call of the three layouts, planner key PRNGKey(0) (the test's); prints one JSON line.
"""
import argparse, json, time
import jax, numpy as np
from rmpc_jax.loop import run_episodes
from rmpc_jax.planners import make_planner
from rmpc_jax.scene import Scene, compile_scene

FREE, OFF_LINE, ON_LINE = (0.3, 0.55), (0.3, 0.07), (0.45, 0.0)
GOALS = {ON_LINE: (0.9, 0.0)}


def push_scene(obstacle, goal=(0.5, 0.0)) -> Scene:
    box = {"category": "box", "size": [0.08, 0.12, 0.08], "x": 0.0, "y": 0.0}
    can = {"category": "tomato_soup_can", "x": obstacle[0], "y": obstacle[1]}
    return Scene.from_dict({"version": 1, "workspace": {"x": [-0.9, 1.2], "y": [-0.7, 0.7]},
                            "robot": {"kind": "rccar", "x": -0.45, "y": 0.0, "yaw": 0.0},
                            "objects": [box, can], "target": 0,
                            "goal": {"x": goal[0], "y": goal[1], "tolerance": 0.05}})


ap = argparse.ArgumentParser()
ap.add_argument("friction"); ap.add_argument("config"); ap.add_argument("--steps", type=int, default=100)
a = ap.parse_args()
name, _, rest = a.config.partition(":")
kw = {}
for item in filter(None, rest.split(",")):
    k, v = item.split("=")
    kw[k] = v if k in ("search", "backend") else int(v)
scenes = [compile_scene(push_scene(o, GOALS.get(o, (0.5, 0.0))), table_friction=a.friction)
          for o in (FREE, OFF_LINE, ON_LINE)]
planner = make_planner(scenes[0], "rmpc", **kw)
t0 = time.time()
logs = run_episodes(scenes, planner, T=a.steps, key=jax.random.PRNGKey(0))
wall = time.time() - t0
shift = []
for s, c in enumerate(scenes):
    q = np.asarray(logs.qpos[s]); n = int(logs.steps[s]); xy = q[:, c.object_qpos[1, :2]]
    shift.append(round(float(np.linalg.norm(xy[n] - xy[0])), 4))
print(json.dumps({"friction": a.friction, "config": name, "settings": kw, "steps_T": a.steps,
                  "layouts": ["free", "off_line", "on_line"],
                  "success": [bool(x) for x in logs.success],
                  "final_distance": [round(float(x), 4) for x in logs.final_distance],
                  "steps": [int(x) for x in logs.steps],
                  "collision_events": [int(x) for x in logs.collision_events],
                  "obstacle_shift_m": shift, "wall_s": round(wall, 1)}), flush=True)
