"""One C MuJoCo step of the pusher's planning model per solver setting, on the look-ahead's own controls.

    python docs/results/bench/levers_2026-12-24/replay_us_per_step.py ROBOT S_L START SETTING ...

START is ``start`` (the development scene of seed 0 as drawn, ``bench --study``'s) or
``push`` (its robot moved behind the target, toward the goal: a look-ahead in contact).
The controls ``(K, H, nu)`` are those the as-built C look-ahead of the bench's weights
applied from START (``rmpc_jax.study.bench.lookahead_fn``); each SETTING
(``I,LS,TOL[,norefsafe]``, ``rmpc_jax.scene.compile.PlanSolver``) replays them with
``mj_step`` on one thread, at the look-ahead timestep 0.1 s / S_L, the settings taking
turns 7 times. Printed per setting: the median microseconds per step and the mean solver
iterations, contacts and constraint rows per step.
"""

import copy
import json
import statistics
import sys
import time

import jax
import mujoco
import numpy as np

from rmpc_jax import rmp
from rmpc_jax.scene import Scene, compile_scene, random_scene
from rmpc_jax.scene.compile import PlanSolver
from rmpc_jax.study import bench

ROUNDS = 7


def scene(robot: str, start: str) -> Scene:
    """The development scene of seed 0, with the robot behind the target for ``push``."""
    s = random_scene(0, num_objects=3, robot=robot)
    if start != "push":
        return s
    d = s.to_dict()
    t, g = d["objects"][d["target"]], d["goal"]
    v = np.array([g["x"] - t["x"], g["y"] - t["y"]])
    v /= np.linalg.norm(v)
    for gap in np.arange(0.06, 0.2, 0.005):  # the closest valid start behind the target
        d["robot"]["x"], d["robot"]["y"] = t["x"] - gap * v[0], t["y"] - gap * v[1]
        try:
            return Scene.from_dict(d)
        except ValueError:
            continue
    raise ValueError("no valid start behind the target")


def replay(m, qpos0, ctrl, sl, count=False):
    """Step ``ctrl (K, H, nu)``, each held for ``sl`` steps; with ``count`` the solver's means."""
    d, stats = mujoco.MjData(m), []
    for k in range(len(ctrl)):
        mujoco.mj_resetData(m, d)
        d.qpos[:] = qpos0
        mujoco.mj_forward(m, d)
        for t in range(ctrl.shape[1]):
            d.ctrl[:] = ctrl[k, t]
            for _ in range(sl):
                mujoco.mj_step(m, d)
                if count:
                    stats.append((d.solver_niter[0], d.ncon, d.nefc))
    return np.mean(stats, axis=0) if count else None


def main(robot: str, sl: str, start: str, *settings: str) -> None:
    """Print one JSON row per setting."""
    sl = int(sl)
    K, H = (32, 40) if robot == "pusher" else (16, 24)
    base = compile_scene(scene(robot, start))
    w = rmp.sample_weights(jax.random.PRNGKey(0), K, include_default=True)
    run, _ = bench.lookahead_fn(base, K, H, 5, backend="c", lookahead_substeps=sl)
    ctrl = run.controls(w)
    models = {}
    for text in settings:
        m = copy.copy(compile_scene(base.scene, plan_solver=PlanSolver.parse(text)).lookahead_mj_model)
        m.opt.timestep = 0.1 / sl
        models[text] = m
    times = {t: [] for t in models}
    for _ in range(ROUNDS):
        for text, m in models.items():
            t0 = time.perf_counter()
            replay(m, base.qpos0(), ctrl, sl)
            times[text].append(time.perf_counter() - t0)
    for text, m in models.items():
        it, ncon, nefc = replay(m, base.qpos0(), ctrl, sl, count=True)
        us = 1e6 * statistics.median(times[text]) / (K * H * sl)
        print(json.dumps({"robot": robot, "start": start, "SL": sl, "solver": text,
                          "us_per_step_1thread": round(us, 2), "solver_iterations_mean": round(float(it), 2),
                          "ncon_mean": round(float(ncon), 2), "nefc_mean": round(float(nefc), 1)}))


if __name__ == "__main__":
    main(*sys.argv[1:])
