"""Per-step trace of one car episode with the push plan: the plan, the lined-up gate, the gear.

``PYTHONPATH=. python docs/results/push_plan_dev/trace.py SCENES.json INDEX OUT.json [METHOD] [--via]``
runs scene INDEX of a run's ``scenes.json`` (its planner key as ``sim_eval``'s for that
index, the MJX world, T = 450) with ``--push-plan`` and writes one row per control step: the
robot and target poses, the action, RMPC's stall count and chosen sample, the plan (first
waypoint, legs, aim, cost) and, for the default weights at the plan's aim, the car's
``g_line``, gear, offset across the push axis, heading cosine and push direction.
``trace_table.py OUT.json`` prints it as a table (``P``: the target moved > 0.5 mm).
The trace of seed 17 (index 7 of ``obstacle48_rmpc_soft/scenes.json``) is ``trace17.txt.gz``.

``--via`` adds ``--reposition`` (``reposition=True``) and, per row, the planner state's via
(``x, y, yaw, on``) and the via the default weights choose without the last one (``v_*``).
``trace72_via.json.gz`` is seed 72 (index 32) at ``5cf78c6``, where the via was an index
(``via``: -1 none) and on for every ``--push-plan`` car run; it was written by a copy of this
script with ``--via`` built in (``trace_via.py``, merged here on 2026-12-25).
"""
import dataclasses as dc
import json
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, '.')
from rmpc_jax import rmp
from rmpc_jax.physics.mjx import physics_step
from rmpc_jax.planners import Observation, make_planner, scene_params
from rmpc_jax.planners.base import field_weights, rmp_inputs
from rmpc_jax.planners.push_plan import scene_plan
from rmpc_jax.rmp import car as rcar
from rmpc_jax.rmp.geometry import robot_footprint
from rmpc_jax.rmp.push import push_geometry
from rmpc_jax.rmp.weights import unpack
from rmpc_jax.scene import compile_scene
from rmpc_jax.scene.schema import Scene
from rmpc_jax.study.config import EvalConfig
from rmpc_jax.study.methods import method_index, planner_config

args = [a for a in sys.argv[1:] if a != '--via']
via = '--via' in sys.argv[1:]
scenes_file, idx, out = args[0], int(args[1]), args[2]
method = args[3] if len(args) > 3 else 'rmpc'
T = 450
raw = json.load(open(scenes_file))[idx]
scene = Scene.from_dict(raw)
cfg = EvalConfig.from_flags(robot='rccar', methods=(method,), push_plan=True, scene_seeds=(0,), scenes=1)
comp = compile_scene(scene)
planner = make_planner(comp, method, pose_approach=cfg.planner.pose_approach, push_plan=True, reposition=via, **planner_config(method, cfg, T))
spec = planner.spec
params = scene_params(comp)
key = jax.random.fold_in(jax.random.PRNGKey(0), 1000 * idx + method_index(method))
state = planner.init(key, params)
step = jax.jit(planner.step)
phys = jax.jit(lambda d, u: physics_step(params.model, d, spec.robot.action_to_ctrl(spec.robot_params, u), spec.substeps))
planf = jax.jit(lambda q, prev: scene_plan(spec, params.arrays, q, prev))

@jax.jit
def probe(q, qd, goal):
    """The car's lined-up gate, gear and offsets for the default weights, toward ``goal``."""
    arrays = dc.replace(params.arrays, goal=goal)
    robot, sc = rmp_inputs(spec, arrays, q, qd)
    w = unpack(field_weights(spec, rmp.default_weights()))
    pose_r, shape_r = robot_footprint(robot)
    geo = push_geometry(robot, sc, pose_r, shape_r, w)
    p_pre = rcar.pose_point(robot, geo)
    f, M, g_line, gear = rcar.car_plan(robot, sc, p_pre, geo.u, geo.slack, w)
    h, start = rcar.rear_axle_pose(robot)
    contact = p_pre - robot.axle * geo.u
    rel = start[:2] - contact
    across = jnp.abs(rel[0] * geo.u[1] - rel[1] * geo.u[0]) - geo.slack
    res = dict(g_line=g_line, gear=gear, across=across, cos_head=jnp.dot(h, geo.u), along=jnp.dot(rel, geo.u), pu=geo.u)
    if via:
        v = rmp.choose_via(robot, sc, field_weights(spec, rmp.default_weights()))
        res.update(v_direct=v.direct, v_cost=v.cost, v_on=v.on.astype(jnp.float32), v_kind=v.kind, v_pose=v.pose)
    return res

d = params.data
oq, rq = spec.oq(), spec.rq()
rows = []
t0 = time.time()
for t in range(T):
    obs = Observation(d.qpos, d.qvel)
    lp = planf(d.qpos, state.first)
    pr = {k: np.asarray(v).round(4).tolist() for k, v in probe(d.qpos, d.qvel, lp.aim).items()}
    u, state = step(state, obs)
    d = phys(d, u)
    q = np.asarray(d.qpos)
    inner = state.inner
    row = dict(t=t, robot=q[rq].tolist(), target=q[oq[0]].tolist(), u=np.asarray(u).tolist(),
               **({'via': np.asarray(state.via).tolist()} if via else {}), still=int(getattr(inner, 'still', -1)), best=int(getattr(inner, 'last_best', -1)),
               first=int(lp.first), legs=int(lp.legs), aim=np.asarray(lp.aim).tolist(), cost=float(lp.cost), **pr)
    rows.append(row)
    if np.linalg.norm(q[oq[0, :2]] - np.asarray(params.arrays.goal)) <= float(params.arrays.tolerance):
        print('success at', t + 1)
        break
print('wall', time.time() - t0, 'steps', len(rows))
json.dump(rows, open(out, 'w'))
