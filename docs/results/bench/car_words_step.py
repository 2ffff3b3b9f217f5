"""The car's study planner step with every Reeds–Shepp word checked, and with the 12 shortest.

    python docs/results/bench/car_words_step.py >> docs/results/bench/car_words_step.txt

Issue 34, lever 2 (a measurement). The car's approach leaf
(:func:`rmpc_jax.rmp.car.car_plan`) charges each Reeds–Shepp word for collisions along 16
poses; ``RS_WORDS`` (:mod:`rmpc_jax.rmp.tuning`) is how many of the 44 words, the shortest,
it checks and chooses from. The planner is ``make_planner(c, "rmpc", backend="c")`` at the
car's study settings (K = 16, H = 12, one draw) on the 3-object development scene of seed
0, the scene of ``bench --study``, traced once with ``RS_WORDS`` = 44 (every word, the
field before) and once with each other value. Each variant is jitted once and stepped
``STEPS`` times in a closed loop from the same start (its own planner state carried on, the
observation fixed) after a first (compile) call; the variants take turns, one step each, so
that the machine's load falls on all alike. Printed: the median step in ms and its rate,
the speed-up over 44, and the largest difference of the chosen actions from 44's.
"""

import statistics
import sys
import time

import jax
import numpy as np

import rmpc_jax.rmp.car as car
from rmpc_jax.planners import make_planner, observe, scene_params
from rmpc_jax.scene import compile_scene, random_scene

STEPS = 15
VARIANTS = (44, 12, 8)


def main(seed: str = "0") -> None:
    """Print one row per ``RS_WORDS``."""
    c = compile_scene(random_scene(int(seed), num_objects=3, robot="rccar"))
    obs = observe(c)
    runs = {}
    for m in VARIANTS:
        car.RS_WORDS = m  # read when the step is traced, below
        planner = make_planner(c, "rmpc", backend="c")
        step = jax.jit(planner.step)
        state = jax.jit(planner.init)(jax.random.PRNGKey(0), scene_params(c))
        u, state = step(state, obs)  # compile
        jax.block_until_ready(u)
        runs[m] = {"step": step, "state": state, "times": [], "u": []}
    for _ in range(STEPS):
        for r in runs.values():
            t0 = time.perf_counter()
            u, r["state"] = r["step"](r["state"], obs)
            jax.block_until_ready(u)
            r["times"].append(time.perf_counter() - t0)
            r["u"].append(np.asarray(u))
    print(time.strftime("%a %b %d %H:%M:%S UTC %Y", time.gmtime()))
    print(f"rccar, scene seed {seed}: study settings, jax {jax.__version__}, {STEPS} steps per "
          "variant after the compile call, taking turns; medians")
    print(f"{'RS_WORDS':>8s} {'step ms':>8s} {'Hz':>7s} {'speed-up':>9s} {'max |u - u_44|':>15s}")
    base = statistics.median(runs[VARIANTS[0]]["times"])
    u0 = np.stack(runs[VARIANTS[0]]["u"])
    for m, r in runs.items():
        t = statistics.median(r["times"])
        du = float(np.max(np.abs(np.stack(r["u"]) - u0)))
        print(f"{m:8d} {1e3 * t:8.1f} {1 / t:7.2f} {base / t:9.2f} {du:15.2e}")


if __name__ == "__main__":
    main(*sys.argv[1:])
