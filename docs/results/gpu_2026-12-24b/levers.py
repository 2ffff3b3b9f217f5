"""Solver settings of the look-ahead's planning model, timed beside their returns (issue #59).

``python docs/results/gpu_2026-12-24b/levers.py --backend warp --samples 1024 --horizon 30
[--variants full,quiet,...] [--plan-hz full,...] [--reference FILE] [--save-reference FILE]
--out FILE``

On the bench's development scene (``random_scene(0, num_objects=6)``, as
``python -m experiments.bench``), each variant is the look-ahead's C model
(``compiled.lookahead_mj_model``) copied with other ``opt.tolerance``, ``opt.ls_tolerance``,
``opt.iterations`` or ``opt.ls_iterations``, put to MJX from that copy and set as the compiled scene's planning
model (``plan_model``, ``plan_data``, ``plan_mj_model``), so that the look-ahead's physics
back end (``--backend``: ``mjx``, ``c`` or ``warp``) and ``make_planner`` both plan with it;
the world's model is unchanged. ``quiet`` (and every variant but ``full``) builds the Warp
back end with ``solver_warnings=False`` (MuJoCo Warp's prints of iteration caps compiled
out). Per variant and K, one JSON row:

* ``lookahead_s``: median of ``--repeats`` calls of the jitted look-ahead ``(K, H)`` at the
  bench's observation, new weights every call, after a first (compile) call that is
  dropped (``rmpc_jax.bench.throughput.timed``, as the bench's ``lookahead_s``), with the
  fastest and slowest call; ``lookahead_steps_per_s`` = ``K H S / lookahead_s``;
* ``plan_hz`` (variants named by ``--plan-hz``): jitted ``make_planner(..., "rmpc",
  search="sample").step`` calls per second, as the bench's;
* accuracy against the ``full`` variant of the same back end and K, on fixed weights
  (``rmp.sample_weights(PRNGKey(seed), K, include_default=True)``) at two states: ``bench``
  (the bench's observation) and ``push`` (the robot behind the target on the side away
  from the goal, the two bounding circles touching, so that the samples push early): the largest and median return
  difference, Spearman's rank correlation of the returns, whether the best sample is the
  same, the return under ``full`` settings lost by taking this variant's best sample
  (``pick_loss``), each rollout's largest object-pose difference over the horizon (m or
  rad; the largest and the median over K), and rollouts that went non-finite;
* with ``--reference`` (a file of ``--save-reference``, e.g. MJX-JAX's ``full`` returns of
  the same weights), the largest return difference from those returns too.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import pathlib
import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from rmpc_jax import rmp
from rmpc_jax.bench.throughput import DEFAULT_SEED, timed
from rmpc_jax.physics.backend import BACKENDS, physics_backend
from rmpc_jax.physics.rollout import DEFAULT_SUBSTEPS, LookaheadConfig, lookahead
from rmpc_jax.planners import Observation, make_planner, observe
from rmpc_jax.planners.base import controller, lookahead_model, make_spec, rmp_policy  # noqa: E501
from rmpc_jax.planners.base import scene_params, start_data, task
from rmpc_jax.scene import WARP_WORLDS, compile_scene, random_scene

# name: (opt settings of the planning model, MuJoCo Warp's iteration-cap prints)
VARIANTS = {  # in the order run (``--budget-s`` skips the last)
    "full": ({}, True),  # the library's: tolerance 1e-8, iterations 6, ls_iterations 10
    "quiet": ({}, False),
    "tol_1e-4": ({"tolerance": 1e-4}, False),
    # 4 line-search iterations kept MuJoCo Warp's returns, 4 Newton iterations its best sample
    # (Warp's CPU back end; README.md)
    "it_4_ls_4": ({"iterations": 4, "ls_iterations": 4}, False),
    "ls_4": ({"ls_iterations": 4}, False),
    "it_4": ({"iterations": 4}, False),
    "tol_1e-4_it_3_ls_6": ({"tolerance": 1e-4, "iterations": 3, "ls_iterations": 6}, False),
    "tol_1e-4_it_2_ls_4": ({"tolerance": 1e-4, "iterations": 2, "ls_iterations": 4}, False),
    "tol_1e-6": ({"tolerance": 1e-6}, False),
    "tol_1e-3": ({"tolerance": 1e-3}, False),
    "tol_1e-4_lstol_0.1": ({"tolerance": 1e-4, "ls_tolerance": 0.1}, False),
    "it_3": ({"iterations": 3}, False),
    "it_2": ({"iterations": 2}, False),
    "ls_6": ({"ls_iterations": 6}, False),
}


def variant_scene(compiled, opt: dict):
    """The compiled scene planning with a copy of its look-ahead model of other ``opt`` values."""
    m = copy.deepcopy(compiled.lookahead_mj_model)
    for k, v in opt.items():
        setattr(m.opt, k, v)
    d = mujoco.MjData(m)
    d.qpos[:] = compiled.qpos0()
    mujoco.mj_forward(m, d)
    if compiled.impl != "jax":
        raise ValueError("impl: the levers plan with MJX-JAX models (the bench's default)")
    return dataclasses.replace(compiled, plan_model=mjx.put_model(m), plan_data=mjx.put_data(m, d),
                               plan_mj_model=m)  # fmt: skip


def build(cv, horizon: int, substeps: int, backend: str, warnings: bool):
    """``(f(obs, weights) -> (returns, objects, nan), physics)``: the jitted look-ahead of ``cv``."""
    from rmpc_jax.physics import warp as warp_lookahead

    spec = make_spec(cv, substeps)
    params = scene_params(cv)
    mj_model = None if backend == "mjx" else cv.lookahead_mj_model
    warp_lookahead.SOLVER_WARNINGS = warnings  # read when the Warp back end is built
    physics = physics_backend(backend, mj_model, params.lookahead_model()[0])

    @jax.jit
    def f(params, obs, w):
        config = LookaheadConfig(horizon, spec.lookahead_substeps, physics=physics)
        traj = lookahead(
            config, lookahead_model(spec, params), start_data(params, obs),
            rmp_policy(spec, params.arrays), controller(spec), w, task(spec, params.arrays),
        )  # fmt: skip
        return traj.returns, traj.objects, traj.nan

    return (lambda obs, w: f(params, obs, w)), physics


def push_observation(compiled) -> Observation:
    """The bench's observation with the robot behind the target, on the side away from the goal."""
    obs = observe(compiled)
    q = np.asarray(obs.qpos)
    target = q[compiled.object_qpos[0, :2]]
    goal = np.asarray(compiled.arrays.goal)[:2]
    away = (target - goal) / max(float(np.linalg.norm(target - goal)), 1e-9)
    # Bounding circles touching: no overlap whatever the target's yaw.
    reach = float(compiled.arrays.radii[0]) + float(compiled.arrays.robot_radius) + 0.003
    robot = target + away * reach
    return Observation(obs.qpos.at[compiled.robot_qpos[:2]].set(jnp.asarray(robot, obs.qpos.dtype)),
                       obs.qvel)  # fmt: skip


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    """Spearman's rank correlation of two finite vectors (ties broken by order)."""
    ra, rb = np.argsort(np.argsort(a)), np.argsort(np.argsort(b))
    return float(np.corrcoef(ra, rb)[0, 1])


def accuracy(mine, full) -> dict:
    """How the returns and object poses of one variant differ from those of ``full``."""
    r, o, nan = (np.asarray(x) for x in mine)
    rf, of, _ = (np.asarray(x) for x in full)
    ok = np.isfinite(r) & np.isfinite(rf)
    diff = np.abs(r[ok] - rf[ok])
    best, best_full = int(np.argmax(np.where(ok, r, -np.inf))), int(np.argmax(rf))
    per = np.abs(o - of).reshape(o.shape[0], -1).max(axis=1)  # (K,) over the horizon
    return {
        "max_return_diff": float(diff.max()) if diff.size else float("nan"),
        "median_return_diff": float(np.median(diff)) if diff.size else float("nan"),
        "spearman": spearman(r[ok], rf[ok]) if ok.sum() > 2 else float("nan"),
        "same_best": best == best_full,
        "pick_loss": float(rf[best_full] - rf[best]),
        "max_object_diff": float(np.nanmax(per)),
        "median_object_diff": float(np.nanmedian(per)),
        "nan": int(nan.sum()),
        "return_spread": float(np.ptp(rf[np.isfinite(rf)])),
    }


def main(argv=None) -> None:
    """Entry point."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--backend", choices=BACKENDS, default="warp")
    p.add_argument("--samples", type=int, nargs="+", default=[1024])
    p.add_argument("--horizon", type=int, default=30)
    p.add_argument("--substeps", type=int, default=DEFAULT_SUBSTEPS)
    p.add_argument("--num-objects", type=int, default=6)
    p.add_argument("--seed", type=int, default=DEFAULT_SEED, help="development scene seed")
    p.add_argument("--repeats", type=int, default=5,
                   help="timed calls after the compile call (0: no timing, accuracy only)")
    p.add_argument("--variants", default=",".join(VARIANTS),
                   help=f"comma-separated, 'full' first (default all: {', '.join(VARIANTS)})")
    p.add_argument("--plan-hz", default="", help="variants whose planner step is timed too")
    p.add_argument("--reference", type=pathlib.Path, default=None,
                   help="JSON of --save-reference: returns of the same weights to compare with")
    p.add_argument("--save-reference", type=pathlib.Path, default=None,
                   help="write the full variant's returns (per K, per state) here")
    p.add_argument("--budget-s", type=float, default=float("inf"),
                   help="start no further variant after this many seconds")
    p.add_argument("--out", type=pathlib.Path, required=True)
    args = p.parse_args(argv)
    names = [v for v in args.variants.split(",") if v]
    unknown = [v for v in names + [v for v in args.plan_hz.split(",") if v] if v not in VARIANTS]
    if unknown:
        p.error(f"--variants/--plan-hz: unknown {unknown}; known: {', '.join(VARIANTS)}")
    if not names or names[0] != "full":
        p.error("--variants: must start with 'full' (the others are compared with it)")
    plan_hz = set(v for v in args.plan_hz.split(",") if v)
    ref = json.loads(args.reference.read_text()) if args.reference and args.reference.exists() else None
    t_start = time.perf_counter()
    compiled = compile_scene(random_scene(args.seed, num_objects=args.num_objects),
                             warp_worlds=max(WARP_WORLDS, *args.samples))  # fmt: skip
    states = {"bench": observe(compiled), "push": push_observation(compiled)}
    dev = jax.devices()[0]
    head = {"device": dev.device_kind, "platform": dev.platform, "jax": jax.__version__,
            "mujoco": mujoco.__version__, "backend": args.backend, "seed": args.seed,
            "template": [compiled.template[0], list(compiled.template[1])], "H": args.horizon,
            "substeps": args.substeps, "repeats": args.repeats}  # fmt: skip
    print(json.dumps(head), flush=True)
    rows, saved = [], {}
    for K in args.samples:
        fixed = rmp.sample_weights(jax.random.PRNGKey(args.seed), K, include_default=True)
        full_out = {}
        for name in names:
            if time.perf_counter() - t_start > args.budget_s:
                print(json.dumps({"skipped": name, "K": K, "why": "--budget-s"}), flush=True)
                continue
            opt, warnings = VARIANTS[name]
            cv = variant_scene(compiled, opt)
            t0 = time.perf_counter()
            f, physics = build(cv, args.horizon, args.substeps, args.backend, warnings)
            keys = iter(jax.random.split(jax.random.PRNGKey(args.seed + 1), args.repeats + 1))
            times = []

            def call():
                t = time.perf_counter()
                out = jax.block_until_ready(f(states["bench"], rmp.sample_weights(next(keys), K)))
                times.append(time.perf_counter() - t)  # noqa: B023
                return out

            nan = float("nan")
            first, t_la = timed(call, args.repeats) if args.repeats else (nan, nan)
            m = cv.lookahead_mj_model
            row = {**head, "variant": name, "K": K,
                   "tolerance": float(m.opt.tolerance), "ls_tolerance": float(m.opt.ls_tolerance),
                   "iterations": int(m.opt.iterations),
                   "ls_iterations": int(m.opt.ls_iterations), "solver_warnings": warnings,
                   "compile_s": round(first - t_la, 2), "lookahead_s": t_la,
                   "lookahead_min_s": min(times[1:], default=nan),
                   "lookahead_max_s": max(times[1:], default=nan),
                   "lookahead_steps_per_s": K * args.horizon * args.substeps / t_la}  # fmt: skip
            if not args.repeats:  # accuracy only: no timing keys (standard JSON)
                for k in ("compile_s", "lookahead_s", "lookahead_min_s", "lookahead_max_s",
                          "lookahead_steps_per_s"):  # fmt: skip
                    row[k] = None
            if args.backend == "warp":
                row["warp_buffers"] = dataclasses.asdict(physics.buffers)
                row["warp_skipped_fields"] = list(physics.skipped)
            for s, obs in states.items():
                out = jax.block_until_ready(f(obs, fixed))
                if name == "full":
                    full_out[s] = out
                    saved.setdefault(str(K), {})[s] = np.asarray(out[0]).tolist()
                row[s] = accuracy(out, full_out[s])
                if ref is not None and str(K) in ref:
                    rr = np.asarray(ref[str(K)][s], np.float64)
                    r = np.asarray(out[0], np.float64)
                    ok = np.isfinite(rr) & np.isfinite(r)
                    row[s]["max_return_diff_vs_reference"] = float(np.abs(r[ok] - rr[ok]).max())
                    row[s]["spearman_vs_reference"] = spearman(r[ok], rr[ok])
            if name in plan_hz and args.repeats:
                from rmpc_jax.physics import warp as warp_lookahead

                warp_lookahead.SOLVER_WARNINGS = warnings
                planner = make_planner(cv, "rmpc", substeps=args.substeps, samples=K,
                                       horizon=args.horizon, backend=args.backend, search="sample")  # fmt: skip
                step = jax.jit(planner.step)
                box = {"state": jax.device_put(planner.init(jax.random.PRNGKey(args.seed)), dev),
                       "obs": states["bench"]}  # fmt: skip

                def plan_once():
                    u, box["state"] = step(box["state"], box["obs"])  # noqa: B023
                    return u

                first_plan, t_plan = timed(plan_once, args.repeats)
                row.update(plan_s=t_plan, plan_hz=1.0 / t_plan,
                           plan_compile_s=round(first_plan - t_plan, 2))  # fmt: skip
            row["variant_wall_s"] = round(time.perf_counter() - t0, 1)
            print(json.dumps(row), flush=True)
            rows.append(row)
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps(rows, indent=2))  # after every row
            if args.save_reference is not None and name == "full":
                args.save_reference.write_text(json.dumps(saved))


if __name__ == "__main__":
    main()
