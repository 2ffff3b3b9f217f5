"""Does the car's approach leaf choose alike over the shortest Reeds–Shepp words only?

    python docs/results/bench/car_words_agree.py FIRST_SEED SEEDS K M [M ...] >> docs/results/bench/car_words_agree.txt

Issue 34, lever 2 (a measurement). For each development floor scene of seeds FIRST_SEED,
FIRST_SEED + 1, ... (``random_scene(seed, robot="rccar")`` with ``3 + seed % 4`` objects, two
more where ``seed % 3 == 0`` when FIRST_SEED > 0, as in the two recorded runs), K car states round
the target (0.2-1.0 m from it, any heading, -0.5..0.5 m/s along it) with K sampled weight
vectors (row 0 the defaults), :func:`rmpc_jax.rmp.car.car_plan` is evaluated with
``RS_WORDS`` = 44 (every word, the leaf before) and with each M. Printed per M: the share of
states whose plan (the leaf's force, ``g_line`` and gear) equals 44's to 1e-5, the share
with the same gear, the 99th percentile and largest difference of the force, and the
time of one jitted, vmapped call over the K states, summed over the scenes (a second call).
"""

import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from rmpc_jax import rmp
from rmpc_jax.planners.base import field_weights, make_spec, rmp_inputs
from rmpc_jax.rmp import car
from rmpc_jax.rmp.geometry import robot_footprint
from rmpc_jax.rmp.push import push_geometry
from rmpc_jax.rmp.weights import unpack
from rmpc_jax.scene import compile_scene, random_scene


def main(first: str = "0", seeds: str = "8", k: str = "512", *ms: str) -> None:
    """Print one row per M (44 first)."""
    first, seeds, K = int(first), int(seeds), int(k)
    Ms = [44] + [int(m) for m in ms or ("8", "12")]
    res = {m: [] for m in Ms}
    times = {m: 0.0 for m in Ms}
    for seed in range(first, first + seeds):
        n_obj = 3 + seed % 4 + 2 * (seed % 3 == 0) * (first > 0)
        c = compile_scene(random_scene(seed, num_objects=n_obj, robot="rccar"))
        spec = make_spec(c)
        rq, oq = spec.rq(), spec.oq()
        rng = np.random.default_rng(seed)
        q0, v0 = np.asarray(c.mjx_data.qpos), np.asarray(c.mjx_data.qvel)
        tgt = q0[oq[0]][:2]
        Q, V = np.repeat(q0[None], K, 0), np.repeat(v0[None], K, 0)
        r, a = rng.uniform(0.2, 1.0, K), rng.uniform(-np.pi, np.pi, K)
        Q[:, rq[0]], Q[:, rq[1]] = tgt[0] + r * np.cos(a), tgt[1] + r * np.sin(a)
        Q[:, rq[2]] = rng.uniform(-np.pi, np.pi, K)
        sp = rng.uniform(-0.5, 0.5, K)
        V[:, rq[0]], V[:, rq[1]] = sp * np.cos(Q[:, rq[2]]), sp * np.sin(Q[:, rq[2]])
        W = rmp.sample_weights(jax.random.PRNGKey(seed), K, include_default=True)
        Q, V = jnp.asarray(Q, jnp.float32), jnp.asarray(V, jnp.float32)

        def plan(q, v, w, spec=spec, arrays=c.arrays):
            robot, scene = rmp_inputs(spec, arrays, q, v)
            wd = unpack(field_weights(spec, w))
            pose_r, shape_r = robot_footprint(robot)
            geo = push_geometry(robot, scene, pose_r, shape_r, wd)
            f, _, g, gear = car.car_plan(robot, scene, car.pose_point(robot, geo), geo.u, geo.slack, wd)
            return jnp.concatenate([f, g[None], gear[None]])

        for m in Ms:
            car.RS_WORDS = m  # read when traced
            j = jax.jit(jax.vmap(plan))
            jax.block_until_ready(j(Q, V, W))
            t = time.perf_counter()
            out = jax.block_until_ready(j(Q, V, W))
            times[m] += time.perf_counter() - t
            res[m].append(np.asarray(out))
    print(time.strftime("%a %b %d %H:%M:%S UTC %Y", time.gmtime()), f"seeds {first}..{first + seeds - 1}, K = {K}")
    base = np.concatenate(res[44])
    for m in Ms:
        x = np.concatenate(res[m])
        same = np.all(np.abs(x - base) <= 1e-5 * (1 + np.abs(base)), 1)
        df = np.linalg.norm(x[:, :2] - base[:, :2], axis=1)
        print(f"M={m:2d}: same plan {same.mean() * 100:6.2f} % of {len(same)} states, same gear "
              f"{(x[:, 3] == base[:, 3]).mean() * 100:6.2f} %, |df| p99 {np.quantile(df, 0.99):.3f} "
              f"max {df.max():.3f}; time {times[m] * 1e3:.1f} ms", flush=True)


if __name__ == "__main__":
    main(*sys.argv[1:])
