"""Time the parts of the car's policy at K states (vmapped, jitted): where its fixed cost lies."""
import sys
import time

sys.path.insert(0, '.')
import jax
import jax.numpy as jnp

from rmpc_jax import reeds_shepp, rmp
from rmpc_jax.planners import make_planner, observe, scene_params
from rmpc_jax.planners.base import field_weights, rmp_inputs, rmp_policy
from rmpc_jax.rmp import car as rcar
from rmpc_jax.rmp.geometry import robot_footprint
from rmpc_jax.rmp.push import push_geometry
from rmpc_jax.rmp.tuning import RS_WORDS
from rmpc_jax.rmp.weights import unpack
from rmpc_jax.scene import compile_scene, random_scene

K = int(sys.argv[1]) if len(sys.argv) > 1 else 16
comp = compile_scene(random_scene(0, num_objects=3, robot="rccar", family="floor"))
planner = make_planner(comp, "rmpc", samples=K, horizon=24, backend="c", search="sample", escape_after=50)
spec = planner.spec
params = scene_params(comp)
pol = rmp_policy(spec, params.arrays)
obs = observe(comp)
W = rmp.sample_weights(jax.random.PRNGKey(0), K, include_default=True)
# K different states: jitter the robot's pose
rq = spec.rq()
qs = jnp.tile(obs.qpos, (K, 1)).at[:, rq[0]].add(jnp.linspace(-0.2, 0.2, K)).at[:, rq[2]].add(jnp.linspace(-1, 1, K))
qd = jnp.tile(obs.qvel, (K, 1))

def inputs(q, v, w):
    """The field's inputs at one state."""
    robot, scene = rmp_inputs(spec, params.arrays, q, v)
    return robot, scene, field_weights(spec, w)

def policy(q, v, w):
    """The look-ahead's policy: field, gear and action."""
    return pol(q, v, 0, w)

def accel(q, v, w):
    """The field alone."""
    robot, scene, w = inputs(q, v, w)
    return rmp.rmp_accel(robot, scene, w)

def plan(q, v, w):
    """The car's approach leaf."""
    robot, scene, w = inputs(q, v, w)
    u = unpack(w)
    pose_r, shape_r = robot_footprint(robot)
    geo = push_geometry(robot, scene, pose_r, shape_r, u)
    return rcar.car_plan(robot, scene, rcar.pose_point(robot, geo), geo.u, geo.slack, u)

def words(q, v, w):
    """The 12 shortest Reeds-Shepp words to a fixed offset pose."""
    robot, scene, w = inputs(q, v, w)
    h, start = rcar.rear_axle_pose(robot)
    goal = start + jnp.array([0.5, 0.3, 1.0])
    ws = reeds_shepp.candidates(start, goal, robot.turn_radius)
    keep = jax.lax.top_k(-ws.length, RS_WORDS)[1]
    return jax.tree.map(lambda x: x[keep], ws)

def collide(q, v, w):
    """Those words and their collision charge."""
    robot, scene, w = inputs(q, v, w)
    ws = words(q, v, w)
    h, start = rcar.rear_axle_pose(robot)
    fin = jnp.isfinite(ws.length)
    safe = reeds_shepp.Path(ws.kinds, jnp.where(fin[:, None], ws.lengths, 0.0), jnp.where(fin, ws.length, 0.0))
    return rcar.collided_length(robot, scene, start, safe, unpack(w)["obstacle_margin"])

def geometry(q, v, w):
    """The push geometry."""
    robot, scene, w = inputs(q, v, w)
    u = unpack(w)
    pose_r, shape_r = robot_footprint(robot)
    return push_geometry(robot, scene, pose_r, shape_r, u)

fns = dict(policy=policy, accel=accel, car_plan=plan, rs_words=words, rs_words_plus_collision=collide, push_geometry=geometry)
jf = {k: jax.jit(jax.vmap(f)) for k, f in fns.items()}
for k, f in jf.items():
    jax.block_until_ready(f(qs, qd, W))
res = {k: [] for k in jf}
for rep in range(5):
    for k, f in jf.items():
        t = time.perf_counter()
        for _ in range(30):
            jax.block_until_ready(f(qs, qd, W))
        res[k].append((time.perf_counter() - t) / 30 * 1e3)
for k, v in res.items():
    print(f"K={K} {k:26s} min {min(v):6.2f} ms  median {sorted(v)[2]:6.2f} ms")
