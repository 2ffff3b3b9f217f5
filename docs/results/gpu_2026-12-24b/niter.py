"""MuJoCo Warp's Newton iterations per world in the look-ahead, per solver setting (issue #59).

``python docs/results/gpu_2026-12-24b/niter.py [--samples K] [--horizon H] [--variants ...] --out FILE``

On a GPU the Warp back end captures the substeps in a CUDA graph whose Newton loop
(``wp.capture_while``) runs until every world of the call has converged or reached
``opt.iterations``: a step costs the most iterations of any of its K worlds. For each
variant of :mod:`levers` (``--backend warp``, iteration-cap prints off), one look-ahead at
each state (``bench``, ``push``) with the fixed weights of ``levers.py``, recording after every
control step MuJoCo Warp's ``solver_niter`` of each world (its last substep's solve): per
state, the mean over worlds and steps, the mean over steps of the most of any world, the
share of steps whose most is the cap, and the share of world-steps at the cap. Runs on
Warp's CPU back end too (the same float32 kernels; no graph there, so no time is saved,
but the iterations are the same).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import jax
import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from levers import VARIANTS, build, push_observation, variant_scene  # noqa: E402

from rmpc_jax import rmp  # noqa: E402
from rmpc_jax.bench.throughput import DEFAULT_SEED  # noqa: E402
from rmpc_jax.physics.rollout import DEFAULT_SUBSTEPS  # noqa: E402
from rmpc_jax.planners import observe  # noqa: E402
from rmpc_jax.scene import WARP_WORLDS, compile_scene, random_scene  # noqa: E402


def main(argv=None) -> None:
    """Entry point."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--samples", type=int, default=1024)
    p.add_argument("--horizon", type=int, default=30)
    p.add_argument("--substeps", type=int, default=DEFAULT_SUBSTEPS)
    p.add_argument("--seed", type=int, default=DEFAULT_SEED)
    p.add_argument("--variants", default="quiet,tol_1e-6,tol_1e-4,tol_1e-3")
    p.add_argument("--out", type=pathlib.Path, required=True)
    args = p.parse_args(argv)
    names = [v for v in args.variants.split(",") if v]
    unknown = [v for v in names if v not in VARIANTS]
    if unknown:
        p.error(f"--variants: unknown {unknown}; known: {', '.join(VARIANTS)}")
    K = args.samples
    compiled = compile_scene(random_scene(args.seed, num_objects=6), warp_worlds=max(WARP_WORLDS, K))
    states = {"bench": observe(compiled), "push": push_observation(compiled)}
    fixed = rmp.sample_weights(jax.random.PRNGKey(args.seed), K, include_default=True)
    rows = []
    for name in names:
        opt, _ = VARIANTS[name]
        cv = variant_scene(compiled, opt)
        f, physics = build(cv, args.horizon, args.substeps, "warp", False)
        cap = int(cv.lookahead_mj_model.opt.iterations)
        record: list[np.ndarray] = []
        inner = physics._step

        def step(flat, qpos, qvel, qacc, ctrl, substeps, *outs, _inner=inner, _p=physics):
            _inner(flat, qpos, qvel, qacc, ctrl, substeps, *outs)
            record.append(_p._worlds[ctrl.shape[0]].data.solver_niter.numpy().copy())  # noqa: B023

        physics._step = step  # looked up at every foreign call
        row = {"variant": name, "K": K, "H": args.horizon, "iterations": cap,
               "tolerance": float(cv.lookahead_mj_model.opt.tolerance),
               "device": jax.devices()[0].device_kind}  # fmt: skip
        for s, obs in states.items():
            record.clear()
            jax.block_until_ready(f(obs, fixed))
            n = np.stack(record)  # (H, K)
            row[s] = {"mean_niter": float(n.mean()), "mean_max_niter": float(n.max(axis=1).mean()),
                      "steps_at_cap": float((n.max(axis=1) >= cap).mean()),
                      "world_steps_at_cap": float((n >= cap).mean()),
                      "max_niter_by_step": n.max(axis=1).tolist()}  # fmt: skip
        print(json.dumps(row), flush=True)
        rows.append(row)
        args.out.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
