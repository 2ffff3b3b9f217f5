"""The study's planner step at look-ahead timesteps of 0.02, 0.025 and 1/30 s, taking turns.

    python docs/results/bench/lookahead_step.py [pusher|rccar] >> docs/results/bench/lookahead_step.txt

Issue 34, lever 1 (a measurement). The planner is ``make_planner(c, "rmpc", backend="c",
lookahead_substeps=S_L)`` at the robot's study settings (the pusher: K = 32, H = 40, CEM
with 3 look-aheads; the car: K = 16, H = 12, one draw) on the 3-object development scene
of seed 0, the scene of ``bench --study``, for S_L = 5, 4 and 3 physics steps per 0.1 s
control step. Each variant is jitted once and stepped ``STEPS`` times in a closed loop from
the same start (its own planner state carried on, the observation fixed) after a first
(compile) call; the variants take turns, one step each, so that the machine's load falls on
all alike. Printed: the median step in ms and its rate, and the speed-up over S_L = 5.
"""

import statistics
import sys
import time

import jax

from rmpc_jax.planners import make_planner, observe, scene_params
from rmpc_jax.scene import compile_scene, random_scene

STEPS = 15
VARIANTS = (5, 4, 3)


def main(robot: str = "pusher") -> None:
    """Print one row per S_L."""
    c = compile_scene(random_scene(0, num_objects=3, robot=robot))
    obs = observe(c)
    runs = {}
    for sl in VARIANTS:
        planner = make_planner(c, "rmpc", backend="c", lookahead_substeps=sl)
        step = jax.jit(planner.step)
        state = jax.jit(planner.init)(jax.random.PRNGKey(0), scene_params(c))
        u, state = step(state, obs)  # compile
        jax.block_until_ready(u)
        runs[sl] = {"step": step, "state": state, "times": []}
    for _ in range(STEPS):
        for sl, r in runs.items():
            t0 = time.perf_counter()
            u, r["state"] = r["step"](r["state"], obs)
            jax.block_until_ready(u)
            r["times"].append(time.perf_counter() - t0)
    spec = planner.spec
    print(time.strftime("%a %b %d %H:%M:%S UTC %Y", time.gmtime()))
    print(f"{robot}: study settings, jax {jax.__version__}, {STEPS} steps per variant after the "
          "compile call, taking turns; medians")
    print(f"{'S_L':>4s} {'timestep s':>11s} {'step ms':>8s} {'Hz':>7s} {'speed-up':>9s}")
    base = statistics.median(runs[VARIANTS[0]]["times"])
    for sl, r in runs.items():
        t = statistics.median(r["times"])
        print(f"{sl:4d} {spec.dt / sl:11.4f} {1e3 * t:8.1f} {1 / t:7.2f} {base / t:9.2f}")


if __name__ == "__main__":
    main(*sys.argv[1:])
