"""Where the pusher's study planner step spends its time with the C MuJoCo look-ahead.

    python docs/results/bench/step_split.py [pusher|rccar] >> docs/results/bench/step_split.txt

Issue 34, levers 1 and 3 (measurements; the script changes nothing in the library). The
planner is ``make_planner(c, "rmpc", backend="c")`` at the robot's study settings (the
pusher: K = 32, H = 40, CEM with 3 look-aheads, 120 host calls per step; the car: K = 16,
H = 12, one draw, 12 host calls) on the 3-object development scene of seed 0, the scene of
``bench --study``. Each variant is jitted once
and stepped ``STEPS`` times in a closed loop from the same start (its own planner state
carried on, the observation fixed), after a first (compile) call; the variants take turns,
one step each, so that the machine's load falls on all alike. Reported: the median step,
the time inside the host call's Python function (``host``) and, of that, in
``mujoco.batch.Batch.step`` (``c_step``).

Variants:

* ``library``: the library's look-ahead, one host call per control step through
  ``rmpc_jax.c_lookahead.c_step_primitive`` (``jax.interpreters.mlir.emit_python_callback``,
  the mechanism of ``jax.pure_callback``, without its ``jax.device_put`` of every argument).
* ``pure_callback``: the same host call through ``jax.pure_callback``, as the library made
  it before (the two arguments' ``device_put`` is timed alone at the end).
* ``..._no_step``: the same host call with ``Batch.step`` skipped (the state returned as
  given): the host call's plumbing and the field, reward and search without physics.
* ``no_call``: no host call at all (the state moved by a constant): the field, reward
  and search alone, as XLA runs them.
"""

import functools
import math
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import rmpc_jax.c_lookahead as cl
from rmpc_jax.planners import make_planner, observe
from rmpc_jax.planners.defaults import STUDY
from rmpc_jax.scene import compile_scene, random_scene

STEPS = 15
TIMES = {"host": 0.0, "c_step": 0.0}
SKIP_STEP = {"on": False}


def timed_host(self, layout, substeps, sizes, flat, state):
    """``CPhysics._host`` with its time and ``Batch.step``'s counted (and optionally skipped)."""
    t0 = time.perf_counter()
    flat, state = np.asarray(flat), np.asarray(state)
    nb = flat.ndim - 1
    lead = np.broadcast_shapes(flat.shape[:nb], state.shape[:nb])
    n = math.prod(lead)
    rows = np.broadcast_to(state, lead + state.shape[nb:]).reshape(n, -1)
    with self._lock:
        b, cols = self._batch(n, self._model(layout, flat.reshape(-1, flat.shape[-1])[0]))
        b.state[:, cols] = rows
        t1 = time.perf_counter()
        if not SKIP_STEP["on"]:
            b.step(nstep=substeps)
        TIMES["c_step"] += time.perf_counter() - t1
        out = b.state[:, cols[: sum(sizes[:4])]].astype(state.dtype)
    TIMES["host"] += time.perf_counter() - t0
    return out.reshape(lead + (out.shape[-1],))


def call_pure_callback(self, model, data, ctrl, substeps):
    """``CPhysics.__call__`` as it was before the library's own primitive: ``jax.pure_callback``."""
    layout = self.layout(model)
    leaves = [functools.reduce(getattr, path, model) for path, _ in layout]
    flat = jnp.concatenate([jnp.ravel(v).astype(jnp.float32) for v in leaves])
    sizes = self._sizes()
    parts = (data.qpos, data.qvel, data.act, data.qacc_warmstart, ctrl)
    state = jnp.concatenate([x.astype(data.qpos.dtype) for x in parts])
    out = jax.pure_callback(
        functools.partial(self._host, layout, int(substeps), sizes),
        jax.ShapeDtypeStruct((sum(sizes[:4]),), state.dtype), flat, state,
        vmap_method="expand_dims",
    )  # fmt: skip
    q, v, a, w = jnp.split(out, np.cumsum(sizes[:3]))
    return data.replace(qpos=q, qvel=v, act=a, qacc_warmstart=w)


def call_none(self, model, data, ctrl, substeps):
    """No host call: the state moved by a constant of the control (no physics)."""
    return data.replace(qpos=data.qpos + 1e-6 * jnp.sum(ctrl))


LIBRARY_CALL = cl.CPhysics.__call__
VARIANTS = {
    "library": (LIBRARY_CALL, False),
    "library_no_step": (LIBRARY_CALL, True),
    "pure_callback": (call_pure_callback, False),
    "pure_callback_no_step": (call_pure_callback, True),
    "no_call": (call_none, False),
}


def main():
    """Time every variant, taking turns, and print the table."""
    cl.CPhysics._host = timed_host
    robot = sys.argv[1] if len(sys.argv) > 1 else "pusher"
    s = STUDY[robot]
    c = compile_scene(random_scene(0, num_objects=3, robot=robot))
    obs = observe(c)
    runs = {}
    for name, (call, _) in VARIANTS.items():
        cl.CPhysics.__call__ = call  # read when the planner's step is traced, below
        planner = make_planner(c, "rmpc", backend="c", samples=s.samples, horizon=s.horizon,
                               search=s.search, disturbance=s.disturbance,
                               **({"iterations": s.iterations} if s.search == "cem" else {}))
        step = jax.jit(planner.step)
        state = jax.device_put(planner.init(jax.random.PRNGKey(0)), jax.devices()[0])
        SKIP_STEP["on"] = VARIANTS[name][1]
        u, state = step(state, obs)  # compile
        runs[name] = {"step": step, "state": state, "first": np.asarray(u), "rows": []}
    assert np.array_equal(runs["library"]["first"], runs["pure_callback"]["first"])
    for _ in range(STEPS):
        for name, r in runs.items():
            SKIP_STEP["on"] = VARIANTS[name][1]
            TIMES.update(host=0.0, c_step=0.0)
            t = time.perf_counter()
            u, r["state"] = r["step"](r["state"], obs)
            jax.block_until_ready(u)
            r["rows"].append((time.perf_counter() - t, TIMES["host"], TIMES["c_step"]))
    print(f"{robot}: K = {s.samples}, H = {s.horizon}, {s.search}; jax {jax.__version__}, "
          f"{STEPS} steps per variant after the compile call, taking turns; medians in ms")
    print(f"{'variant':22s} {'step':>7s} {'host':>7s} {'c_step':>7s} {'rest':>7s} {'Hz':>6s}")
    for name, r in runs.items():
        step_ms, host_ms, c_ms = 1e3 * np.median(np.array(r["rows"]), axis=0)
        print(f"{name:22s} {step_ms:7.1f} {host_ms:7.1f} {c_ms:7.1f} {step_ms - host_ms:7.1f} "
              f"{1e3 / step_ms:6.2f}")  # fmt: skip
    x = np.ones((32, 40), np.float32)
    y = np.ones((1, 946), np.float32)
    cpu = jax.devices("cpu")[0]
    t = time.perf_counter()
    for _ in range(1000):
        jax.device_put((y, x), cpu)
    print(f"jax.device_put of a (1, 946) and a (32, 40) array: "
          f"{1e3 * (time.perf_counter() - t):.1f} us each")


if __name__ == "__main__":
    main()
