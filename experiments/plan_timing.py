"""Print the compile time and the time of one ``rmpc`` step (a measurement, not a test).

``python -m experiments.plan_timing [--samples 64 --horizon 20 --num-objects 6]``
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time


def main(argv=None) -> None:
    """Entry point."""
    p = argparse.ArgumentParser(prog="python -m experiments.plan_timing", description=__doc__)
    p.add_argument("--samples", type=int, default=64, help="K")
    p.add_argument("--horizon", type=int, default=20, help="H")
    p.add_argument("--num-objects", type=int, default=6, help="N")
    p.add_argument("--seed", type=int, default=0, help="development scene seed")
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args(argv)

    import jax
    import mujoco

    from rmpc_jax.planners import make_planner, observe
    from rmpc_jax.scene import compile_scene, random_scene

    c = compile_scene(random_scene(args.seed, num_objects=args.num_objects))
    planner = make_planner(c, "rmpc", samples=args.samples, horizon=args.horizon,
                           search="sample")  # one draw of K per step
    step = jax.jit(planner.step)
    state, obs = planner.init(jax.random.PRNGKey(0)), observe(c)
    t0 = time.perf_counter()
    u, state = step(state, obs)
    jax.block_until_ready(u)
    compile_s = time.perf_counter() - t0
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        u, state = step(state, obs)
        jax.block_until_ready(u)
        times.append(time.perf_counter() - t0)
    step_s = statistics.median(times)
    print(json.dumps({
        "device": jax.devices()[0].device_kind, "cores": os.cpu_count(),
        "jax": jax.__version__, "mujoco": mujoco.__version__, "template": c.template,
        "K": args.samples, "H": args.horizon, "substeps": planner.spec.substeps,
        "compile_plus_first_step_s": round(compile_s, 2), "step_s_median": round(step_s, 4),
        "plan_hz": round(1 / step_s, 2),
    }))


if __name__ == "__main__":
    main()
