"""Old (rmp_accel + car_gear: two plans) vs new (rmp_accel_and_gear: one plan) policy, same process.

Run from a checkout with the fix: PYTHONPATH=. python docs/results/push_plan_dev/bench_k32/ab/ab.py 15 pp

Checks bitwise equality of the planner steps' actions/states over a run of steps, counts the
fusions of the look-ahead's scan body, and times the steps interleaved at K = 16 and 32.
"""
import re, statistics, sys, time
import numpy as np
import jax, jax.numpy as jnp
from rmpc_jax import rmp
from rmpc_jax.planners import base, make_planner, observe, rmpc_base
from rmpc_jax.rmp.car import car_gear
from rmpc_jax.scene import compile_scene, random_scene

def old_rmp_policy(spec, arrays):
    def policy(qpos, qvel, t, weights):
        robot, scene = base.rmp_inputs(spec, arrays, qpos, qvel)
        weights = base.field_weights(spec, weights)
        accel = rmp.rmp_accel(robot, scene, weights)
        gear = car_gear(robot, scene, weights) if spec.pose_approach else None
        rq = spec.rq()
        return spec.robot.accel_to_action(spec.robot_params, qvel[rq], accel, spec.dt, qpos_r=qpos[rq], gear=gear)
    return policy

new_rmp_policy = base.rmp_policy
comp = compile_scene(random_scene(0, num_objects=3, robot="rccar")); obs = observe(comp)
R = int(sys.argv[1]); pp_opts = [False, True] if "pp" in sys.argv else [False]
fns, states = {}, {}
for K in (16, 32):
    for pp in pp_opts:
        for name, pol in (("old", old_rmp_policy), ("new", new_rmp_policy)):
            pl = make_planner(comp, "rmpc", samples=K, horizon=24, backend="c", search="sample", disturbance=1.0, push_plan=pp)
            step = jax.jit(pl.step)
            s0 = jax.device_put(pl.init(jax.random.PRNGKey(0)), jax.devices()[0])
            rmpc_base.rmp_policy = pol
            try:
                txt = step.lower(s0, obs).compile().as_text()
                u, s = step(s0, obs); jax.block_until_ready(u)
            finally:
                rmpc_base.rmp_policy = new_rmp_policy
            body = re.search(r"body=(%[\w.\-]+)[^\n]*known_trip_count\":\{\"n\":\"24\"", txt).group(1)
            blk = [b for b in re.split(r"\n\n", txt) if b.lstrip().startswith(body + " ")][0]
            tag = f"K{K}{'pp' if pp else ''}_{name}"
            print(tag, "scan-body fusions", len(re.findall(r"\bfusion\(", blk)), flush=True)
            # bitwise: 8 steps from the same init, obs fixed
            outs, st = [], s0
            for _ in range(8):
                u, st = step(st, obs); outs.append([np.asarray(x) for x in jax.tree.leaves((u, st))])
            states[tag] = outs
            box = {"s": st}
            def once(step=step, box=box):
                u, box["s"] = step(box["s"], obs)
                return u
            fns[tag] = once
for K in (16, 32):
    for pp in pp_opts:
        a, b = states[f"K{K}{'pp' if pp else ''}_old"], states[f"K{K}{'pp' if pp else ''}_new"]
        same = all(np.array_equal(x, y) for ra, rb in zip(a, b) for x, y in zip(ra, rb))
        print(f"K{K}{'pp' if pp else ''}: 8 steps old == new bitwise: {same}")
T = {k: [] for k in fns}
for r in range(R):
    for k, f in fns.items():
        t = time.perf_counter(); jax.block_until_ready(f()); T[k].append(time.perf_counter() - t)
for k, v in T.items():
    q = statistics.quantiles(v, n=4)
    print(f"{k:12s} median {statistics.median(v)*1e3:6.1f} ms  IQR [{q[0]*1e3:5.1f},{q[2]*1e3:5.1f}]  min {min(v)*1e3:5.1f}  -> {1/statistics.median(v):5.1f} Hz")
