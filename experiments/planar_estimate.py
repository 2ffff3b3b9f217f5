"""Would a hand-written planar JAX physics path beat MJX on CPU? A throughput estimate.

``python -m experiments.planar_estimate [--samples K] [--horizon H] [--dt DT] [--out FILE]``

It times the cheapest credible alternative JAX physics path for the planar case
(:mod:`rmpc_jax.bench.planar`) on the bench's scene: every footprint covered by a few discs, penalty contacts (spring-damper
normal force, regularised Coulomb friction) between the discs of different bodies,
regularised table friction on each body, a velocity servo on the robot, and semi-implicit
Euler, all dense (no scatter), batched over K with ``vmap``. It is a sketch: not validated
against C MuJoCo and not used by the planners.

Explicit penalty contacts and regularised friction need a step well below MJX's 0.02 s: the
table friction, regularised over 1 cm/s, is a stiff damper, stable only below 4 ms (checked
by ``--dt``). So the fair unit is **simulated seconds per wall
second** over K rollouts, and this reports it beside MJX's batched ``mjx.step`` (the
bench's ``physics_only`` timing, same scene, same K and H, same process) and C MuJoCo's
``mujoco.rollout``.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib


def main(argv=None) -> dict:
    """Time the planar sketch, MJX and C MuJoCo on the bench scene; print and write JSON."""
    p = argparse.ArgumentParser(prog="python -m experiments.planar_estimate", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--samples", type=int, default=64, help="K")
    p.add_argument("--horizon", type=int, default=20, help="H, control steps of 0.1 s")
    p.add_argument("--dt", type=float, default=0.002, help="planar physics step (s)")
    p.add_argument("--num-objects", type=int, default=6, help="N")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", type=pathlib.Path, default=pathlib.Path("results/planar_estimate.json"))
    args = p.parse_args(argv)
    import jax

    from rmpc_jax.bench.planar import (
        GRAVITY,
        SLIP,
        TABLE_FRICTION,
        make_geometry,
        planar_rollouts_fn,
    )
    from rmpc_jax.bench.throughput import (
        DEFAULT_SEED,
        c_rollout_steps_per_s,
        physics_only_fn,
        timed,
    )
    from rmpc_jax.physics.rollout import DEFAULT_SUBSTEPS
    from rmpc_jax.scene import TIMESTEP, compile_scene, random_scene

    for name in ("samples", "horizon", "num_objects", "repeats"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')}: must be >= 1")
    # The explicit, regularised table friction is a damper of mu m g / SLIP: stable below
    # dt = 2 SLIP / (mu g) (4 ms); the contact springs allow more (2 / 90 rad/s = 22 ms).
    limit = 2.0 * SLIP / (TABLE_FRICTION * GRAVITY)
    if not 0.0 < args.dt < limit:
        p.error(f"--dt: must be in (0, {limit:.4f}) s, where the explicit table friction is stable")
    K, H, S = args.samples, args.horizon, DEFAULT_SUBSTEPS
    control_dt = S * TIMESTEP
    compiled = compile_scene(random_scene(DEFAULT_SEED, num_objects=args.num_objects))
    sim_s = K * H * control_dt  # simulated seconds per call, all samples

    geom, state0 = make_geometry(compiled)
    run, inner = planar_rollouts_fn(geom, state0, K, H, args.dt, control_dt)
    planar_compile, planar_t = timed(run, args.repeats)
    mjx_compile, mjx_t = timed(physics_only_fn(compiled, K, H, S), args.repeats)
    c_steps = c_rollout_steps_per_s(compiled, K, H * S, args.repeats, os.cpu_count() or 1)
    out = {
        "device": jax.devices()[0].device_kind, "cores": os.cpu_count(),
        "jax": jax.__version__, "samples": K, "horizon": H, "num_objects": args.num_objects,
        "planar_dt": args.dt, "planar_steps_per_s": K * H * inner / planar_t,
        "planar_sim_s_per_s": sim_s / planar_t, "planar_compile_s": planar_compile,
        "mjx_dt": TIMESTEP, "mjx_steps_per_s": K * H * S / mjx_t, "mjx_sim_s_per_s": sim_s / mjx_t,
        "mjx_compile_s": mjx_compile, "c_rollout_sim_s_per_s": c_steps * TIMESTEP,
    }  # fmt: skip
    out["ratio_planar_vs_mjx"] = out["planar_sim_s_per_s"] / out["mjx_sim_s_per_s"]
    out["ratio_planar_vs_c_rollout"] = out["planar_sim_s_per_s"] / out["c_rollout_sim_s_per_s"]
    print(json.dumps(out))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    main()
