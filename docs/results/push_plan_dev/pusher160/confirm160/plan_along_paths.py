"""The push plan's legs re-planned along the recorded target paths of both runs.

``PYTHONPATH=. python docs/results/push_plan_dev/pusher160/confirm160/plan_along_paths.py [SEED ...]``
(from the repository root; default: 300242 300258 300271): for each step of each run's episode,
``scene_plan`` at the recorded target position (obstacles at their start poses, the last
step's ``first`` held) and prints the number of legs, and the first step where the two runs'
robot paths part. The plan as of the commit checked out (the runs: 3ebc669).
"""
import gzip
import json
import pathlib
import sys

import jax
import jax.numpy as jnp
import numpy as np

from rmpc_jax.planners import make_planner, observe
from rmpc_jax.planners.push_plan import scene_plan
from rmpc_jax.scene import compile_scene, random_scene

HERE = pathlib.Path(__file__).parent


def rows(run):
    """The episodes of ``run`` by scene seed."""
    with gzip.open(HERE / run / "episodes.jsonl.gz", "rt") as f:
        return {r["seed"]: r for r in map(json.loads, f)}


plan, base = rows("rmpc_plan"), rows("rmpc_base")
for seed in [int(s) for s in sys.argv[1:]] or [300242, 300258, 300271]:
    c = compile_scene(random_scene(seed, num_objects=3, robot="pusher"))
    spec = make_planner(c, "rmp").spec
    q0 = observe(c).qpos
    oq = np.asarray(spec.oq())
    f = jax.jit(lambda q, prev, spec=spec, c=c: scene_plan(spec, c.arrays, q, prev))
    for name, runs in (("plan", plan), ("base", base)):
        legs, prev = [], -2  # the planner state before its first plan
        for xy in runs[seed]["target_path"]:
            p = f(q0.at[oq[0][:2]].set(jnp.asarray(xy[:2], jnp.float32)), prev)
            prev = int(p.first)
            legs.append(int(p.legs))
        print(seed, name, "steps", len(legs), "legs", "".join(map(str, legs[:80])))
    a, b = np.asarray(plan[seed]["robot_path"]), np.asarray(base[seed]["robot_path"])
    n = min(len(a), len(b))
    apart = np.linalg.norm(a[:n, :2] - b[:n, :2], axis=1) > 1e-6
    print("  robot paths part at step", int(np.argmax(apart)) if apart.any() else None)
