"""What one C MuJoCo step of the pusher's planning model costs, and what its options buy.

    python docs/results/bench/mj_step_profile.py > docs/results/bench/mj_step_profile.txt

Issue 34, lever 1, first measurement (no variant is adopted here). The bench scene
(``random_scene(0, num_objects=6)``, docs/benchmarks.md) and the pusher study's 3-object
development scene of seed 0 (``bench --study``): the robot starts touching the target's -x
face and is driven along +x for 2 s (100 steps of 0.02 s, the look-ahead's physics step),
the contact-rich case of a look-ahead. Each variant changes one option of the planning
model's ``MjModel`` (``CompiledScene.lookahead_mj_model``) and reports the median time of one
``mj_step`` over 5 repeats of the 100 steps (one thread), the mean solver iterations and
constraint rows, and how far the target ends from where the model as built puts it (m, rad
for yaw): how much the variant would change a pushed outcome.
"""

import copy
import time

import mujoco
import numpy as np

from rmpc_jax.scene import compile_scene, random_scene

STEPS, REPEATS = 100, 5


def push_sequence(c):
    """``(qpos0, ctrl (STEPS, nu))``: the robot behind the target, driven along +x."""
    m = c.lookahead_mj_model
    q = np.array(c.qpos0(), np.float64)
    hx = float(c.arrays.shapes[0, 0])
    tq = np.asarray(c.object_qpos[0])
    rq = np.asarray(c.robot_qpos)
    q[rq[0]] = q[tq[0]] - hx - float(c.arrays.robot_half[0]) - 0.003
    q[rq[1]] = q[tq[1]]
    ctrl = np.zeros((STEPS, m.nu))
    ctrl[:, 0] = 0.15  # forward velocity target of the robot's x actuator (m/s)
    return q, ctrl


def run(m, q0, ctrl, tq):
    d = mujoco.MjData(m)
    times, iters, efc = [], [], []
    for _ in range(REPEATS):
        mujoco.mj_resetData(m, d)
        d.qpos[:] = q0
        mujoco.mj_forward(m, d)
        t0 = time.perf_counter()
        for t in range(STEPS):
            d.ctrl[:] = ctrl[t]
            mujoco.mj_step(m, d)
            iters.append(int(d.solver_niter[0]))
            efc.append(int(d.nefc))
        times.append((time.perf_counter() - t0) / STEPS)
    return np.median(times), np.mean(iters), np.mean(efc), d.qpos[tq].copy()


def variants(m):
    def opt(**kw):
        def f(mm):
            for k, v in kw.items():
                setattr(mm.opt, k, v)
        return f

    def disable(flag):
        def f(mm):
            mm.opt.disableflags |= flag
        return f

    yield "as built (Newton, iterations %d, ls %d, %s cone)" % (
        m.opt.iterations, m.opt.ls_iterations,
        "pyramidal" if m.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL else "elliptic"), None
    yield "iterations 3", opt(iterations=3)
    yield "iterations 1", opt(iterations=1)
    yield "ls_iterations 3", opt(ls_iterations=3)
    yield "solver CG", opt(solver=mujoco.mjtSolver.mjSOL_CG)
    yield "solver PGS", opt(solver=mujoco.mjtSolver.mjSOL_PGS)
    yield "elliptic cone", opt(cone=mujoco.mjtCone.mjCONE_ELLIPTIC)
    yield "integrator Euler", opt(integrator=mujoco.mjtIntegrator.mjINT_EULER)
    yield "no frictionloss", disable(mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS)
    yield "no warmstart", disable(mujoco.mjtDisableBit.mjDSBL_WARMSTART)


def main():
    scenes = {"bench, 6 objects": compile_scene(random_scene(0, num_objects=6)),
              "study, 3 objects": compile_scene(random_scene(0, num_objects=3))}
    for name, c in scenes.items():
        base = c.lookahead_mj_model
        q0, ctrl = push_sequence(c)
        tq = np.asarray(c.object_qpos[0])
        print(f"== {name}: template {c.template}, nv = {base.nv}, contact pairs {base.npair}, "
              f"geoms {base.ngeom}, {STEPS} steps of {base.opt.timestep} s")
        print(f"{'variant':48s} {'us/step':>8s} {'x':>6s} {'iters':>6s} {'nefc':>6s} "
              f"{'target moved (m)':>16s} {'vs built: xy (m), yaw (rad)':>28s}")
        ref = None
        t_ref = None
        for label, change in variants(base):
            m = copy.copy(base)
            if change is not None:
                change(m)
            dt, it, ne, tgt = run(m, q0, ctrl, tq)
            if ref is None:
                ref, t_ref = tgt, dt
            moved = float(np.linalg.norm(tgt[:2] - q0[tq[:2]]))
            dxy = float(np.linalg.norm(tgt[:2] - ref[:2]))
            dyaw = float(abs(tgt[2] - ref[2]))
            print(f"{label:48s} {dt * 1e6:8.1f} {t_ref / dt:6.2f} {it:6.2f} {ne:6.1f} "
                  f"{moved:16.4f} {dxy:14.2e} {dyaw:13.2e}")


if __name__ == "__main__":
    main()
