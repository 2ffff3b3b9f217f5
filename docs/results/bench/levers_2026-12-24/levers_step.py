"""Issue #58's planning-model levers on the study's planner step, taking turns in one process.

    python docs/results/bench/levers_2026-12-24/levers_step.py [pusher|rccar] >> levers_step.txt

Each variant is ``make_planner(c, "rmpc", backend="c", lookahead_substeps=S_L)`` at the
robot's study settings (the pusher: K = 32, H = 40, CEM with 3 look-aheads; the car: K = 16,
H = 24, one draw) on the 3-object development scene of seed 0 (``bench --study``'s), its
scene compiled with ``compile_scene(plan_solver=..., prune_obstacle_pairs=...)``. Each is
jitted once and stepped ``STEPS`` times from the same start (its own planner state carried
on, the observation fixed) after a first (compile) call; the variants take turns, one step
each, so that the machine's load falls on all alike. Then the C MuJoCo cost of the physics
alone at each setting: ``mujoco.rollout`` of the controls that the as-built look-ahead of
the bench's weights applied (one recording per S_L; ``rmpc_jax.study.bench.c_replay_steps_per_s``,
two threads), taking turns ``ROUNDS`` times. Printed: the median step and its rate, the
speed-up over the first variant, and the replay's substeps/s (look-ahead substeps).
"""

import statistics
import sys
import time

import jax

from rmpc_jax import rmp
from rmpc_jax.planners import make_planner, observe, scene_params
from rmpc_jax.planners.defaults import STUDY
from rmpc_jax.scene import compile_scene, random_scene
from rmpc_jax.scene.compile import PlanSolver
from rmpc_jax.study import bench

STEPS = 11
ROUNDS = 5
VARIANTS = {  # name: (S_L, plan solver, pruned pairs)
    "pusher": (("as built", 5, None, False), ("tolerance 1e-4", 5, "6,10,1e-4", False),
               ("3 iterations", 5, "3,10,1e-8", False), ("pruned pairs", 5, None, True),
               ("S_L 3", 3, None, False), ("S_L 3, refsafe off", 3, "6,10,1e-8,norefsafe", False),
               ("S_L 3, refsafe off, pruned, 1e-4", 3, "6,10,1e-4,norefsafe", True)),
    "rccar": (("as built", 5, None, False), ("tolerance 1e-4", 5, "6,10,1e-4", False),
              ("pruned pairs", 5, None, True), ("S_L 3, refsafe off", 3, "6,10,1e-8,norefsafe", False)),
}


def main(robot: str = "pusher") -> None:
    """Print one row per variant."""
    scene = random_scene(0, num_objects=3, robot=robot)
    study = STUDY[robot]
    runs = {}
    for name, sl, solver, prune in VARIANTS[robot]:
        c = compile_scene(scene, prune_obstacle_pairs=prune,
                          plan_solver=None if solver is None else PlanSolver.parse(solver))
        obs = observe(c)
        planner = make_planner(c, "rmpc", backend="c", lookahead_substeps=sl)
        step = jax.jit(planner.step)
        state = jax.jit(planner.init)(jax.random.PRNGKey(0), scene_params(c))
        u, state = step(state, obs)  # compile
        jax.block_until_ready(u)
        runs[name] = {"c": c, "sl": sl, "obs": obs, "step": step, "state": state, "times": [],
                      "replay": []}
    for _ in range(STEPS):
        for r in runs.values():
            t0 = time.perf_counter()
            u, r["state"] = r["step"](r["state"], r["obs"])
            jax.block_until_ready(u)
            r["times"].append(time.perf_counter() - t0)
    K, H = study.samples, study.horizon
    w = rmp.sample_weights(jax.random.PRNGKey(0), K, include_default=True)
    ctrl = {}
    for r in runs.values():  # the as-built look-ahead's controls, one recording per S_L
        if r["sl"] not in ctrl:
            run, _ = bench.lookahead_fn(compile_scene(scene), K, H, 5, backend="c",
                                        lookahead_substeps=r["sl"])
            ctrl[r["sl"]] = run.controls(w)
    for _ in range(ROUNDS):
        for r in runs.values():
            r["replay"].append(bench.c_replay_steps_per_s(r["c"], ctrl[r["sl"]], 5, r["sl"], 1, 2))
    print(time.strftime("%a %b %d %H:%M:%S UTC %Y", time.gmtime()))
    print(f"{robot}: study settings (K = {K}, H = {H}, {study.search}), jax {jax.__version__}, "
          f"{STEPS} steps per variant after the compile call, taking turns; medians")
    print(f"{'variant':34s} {'S_L':>3s} {'plan solver':>22s} {'step ms':>8s} {'Hz':>6s} "
          f"{'speed-up':>8s} {'C replay substeps/s':>20s}")
    base = statistics.median(next(iter(runs.values()))["times"])
    for (name, sl, _, _), r in zip(VARIANTS[robot], runs.values()):
        t = statistics.median(r["times"])
        print(f"{name:34s} {sl:3d} {bench.solver_label(r['c'].lookahead_mj_model):>22s} "
              f"{1e3 * t:8.1f} {1 / t:6.2f} {base / t:8.2f} {statistics.median(r['replay']):20.0f}")


if __name__ == "__main__":
    main(*sys.argv[1:])
