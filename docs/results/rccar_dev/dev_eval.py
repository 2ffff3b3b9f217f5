"""Dev-set car episodes (never held-out): batched per template, T_max steps, per-step logs.

usage: python dev_eval.py SCENES.json OUT.npz --method rmp --pose default|on|off --T 300 [--K 16 --H 12]
       [--shaping BETA] [--backend mjx|c] [--sample-stage] [--tie-break on|off] [--tune K=V,...]
       [--search sample|cem --iterations N] [--keep-best]
"""
import argparse
import json
import time

import jax
import numpy as np

from rmpc_jax.loop import run_episodes
from rmpc_jax.planners import make_planner
from rmpc_jax.scene import Scene, compile_scene

ap = argparse.ArgumentParser()
ap.add_argument("scenes")
ap.add_argument("out")
ap.add_argument("--method", default="rmp")
ap.add_argument("--pose", default="default")
ap.add_argument("--T", type=int, default=300)
ap.add_argument("--K", type=int, default=16)
ap.add_argument("--H", type=int, default=12)
ap.add_argument("--limit", type=int, default=0)
ap.add_argument("--shaping", type=float, default=0.0, help="rmpc: reward shaping scale")
ap.add_argument("--backend", default="mjx", help="rmpc, mpc: look-ahead physics (mjx or c)")
ap.add_argument("--sample-stage", action="store_true", help="rmpc: sample stage_distance over rmp.STAGE_RANGE")
ap.add_argument("--nogear", action="store_true", help="mapping's own gear rule (car_gear -> 0)")
ap.add_argument("--search", default="", help="rmpc: sample or cem (default: the study's)")
ap.add_argument("--iterations", type=int, default=0, help="rmpc --search cem: look-aheads per step")
ap.add_argument("--keep-best", action="store_true", help="rmpc sample: draw around the last winner")
ap.add_argument("--tie-break", default="default", help="rmpc: on, off or default (on for the car)")
ap.add_argument("--tune", default="", help="field constants, e.g. RS_GEAR=0.3 (rmpc_jax.rmp.tuning)")
ap.add_argument("--rp", default="", help="robot overrides, e.g. max_speed=0.5,approach_speed=0.5")
a = ap.parse_args()
if a.nogear:
    import jax.numpy as jnp
    import rmpc_jax.planners.base as base
    base.car_gear = lambda *args: jnp.zeros(())

for kv in filter(None, a.tune.split(",")):  # a dev experiment on the field's constants
    import rmpc_jax.rmp.car as car_mod
    import rmpc_jax.rmp.tuning as tuning_mod

    k, v = kv.split("=")
    assert hasattr(tuning_mod, k), k
    for mod in (tuning_mod, car_mod):
        if hasattr(mod, k):
            setattr(mod, k, float(v))
raw = json.load(open(a.scenes))
for r in raw:
    for kv in filter(None, a.rp.split(",")):
        k, v = kv.split("=")
        r["robot"][k] = float(v)
scenes = [Scene.from_dict(r) for r in raw]
if a.limit:
    scenes = scenes[: a.limit]
groups = {}
for i, s in enumerate(scenes):
    groups.setdefault(s.template_key(), []).append(i)
kw = {} if a.pose == "default" else {"pose_approach": a.pose == "on"}
if a.method in ("rmpc", "mpc"):
    kw.update(samples=a.K, horizon=a.H)
if a.shaping:
    kw.update(shaping=a.shaping)
if a.backend != "mjx":
    kw.update(backend=a.backend)
if a.search:
    kw.update(search=a.search)
if a.iterations:
    kw.update(iterations=a.iterations)
if a.keep_best:
    kw.update(keep_best=True)
if a.tie_break != "default":
    kw.update(tie_break=a.tie_break == "on")
if a.sample_stage:  # (commit e09f4b0 sampled it by default: the same draws)
    from rmpc_jax import rmp

    ranges = np.array(rmp.DEFAULT_RANGES)
    ranges[rmp.WEIGHT_NAMES.index("stage_distance")] = rmp.STAGE_RANGE
    kw.update(ranges=ranges)
res = {}
t0 = time.time()
for key, idx in groups.items():
    cs = [compile_scene(scenes[i]) for i in idx]
    planner = make_planner(cs[0], a.method, **kw)
    logs = run_episodes(cs, planner, T=a.T, key=jax.random.PRNGKey(0))
    q = np.asarray(logs.qpos)
    oq = cs[0].object_qpos
    rq = cs[0].robot_qpos
    for j, i in enumerate(idx):
        g = np.array([scenes[i].goal.x, scenes[i].goal.y])
        d = np.linalg.norm(q[j][:, oq[0, :2]] - g, axis=1)  # (T+1,)
        res[i] = dict(
            dist=d, moved=np.asarray(logs.moved[j]), success=bool(logs.success[j]),
            steps=int(logs.steps[j]), final=float(logs.final_distance[j]),
            coll=float(logs.collision_ratio[j]), nan=int(logs.nan_count[j]),
            robot=q[j][:, rq], target=q[j][:, oq[0]],
        )
    print(key, len(idx), f"{time.time() - t0:.0f}s", flush=True)
n = len(scenes)
np.savez(a.out, **{f"{k}_{i}": v for i in range(n) for k, v in res[i].items()})
succ = np.array([res[i]["success"] for i in range(n)])
steps = np.array([res[i]["steps"] for i in range(n)])
print(json.dumps(dict(
    method=a.method, pose=a.pose, T=a.T, shaping=a.shaping, backend=a.backend, sample_stage=a.sample_stage, tie_break=a.tie_break, tune=a.tune, K=a.K, H=a.H, search=a.search, iterations=a.iterations, keep_best=a.keep_best, n=n, success=int(succ.sum()),
    final_mean=float(np.mean([res[i]["final"] for i in range(n)])),
    coll_mean=float(np.mean([res[i]["coll"] for i in range(n)])),
    steps_success=sorted(int(s) for s in steps[succ]),
    nan=int(sum(res[i]["nan"] for i in range(n))), secs=round(time.time() - t0),
)), flush=True)
