"""Throughput of the RMPC look-ahead and planner against C MuJoCo and a sequential reference.

``python -m experiments.bench [--out FILE] [--samples K ...] [--horizon H ...]
[--num-objects N] [--substeps S] [--lookahead-substeps S_L ...] [--plan-solver I,LS,TOL ...]
[--levers] [--devices N] [--robot KIND] [--study] [--push-plan]``

For each configuration (K, H), pairing ``--samples`` and ``--horizon`` element-wise, at each
``--lookahead-substeps`` S_L (default: S) and each ``--plan-solver`` setting of the planning
model (default: as built; the ``plan_solver`` key), on one random development scene, it
prints one JSON object and writes the list to ``--out``:

* ``lookahead_steps_per_s``: physics steps per second inside one jitted RMPC look-ahead
  (RMPflow field and reward included), ``K * H * S_L`` over the median call time; the
  look-ahead steps S_L of ``S / S_L`` timesteps per control step;
* ``plan_hz``: jitted ``make_planner(c, "rmpc", samples=K, horizon=H).step`` calls per second
  (with ``--study``, at the ``--robot``'s study settings, the ``planner`` key: the search,
  its look-aheads per step and the reward's disturbance weight, as ``sim_eval`` runs it;
  with ``--push-plan``, wrapped in the push plan, ``make_planner(..., push_plan=True)``);
* ``c_rollout_steps_per_s``: ``mujoco.rollout.rollout`` of open-loop controls of the same
  shape (K rollouts of ``H * S`` steps) on ``compiled.mj_model``, one thread per core;
* ``reference_steps_per_s``: :mod:`rmpc_jax.reference` (NumPy RMPflow + ``mj_step`` in
  Python loops), run on ``--reference-samples`` samples and extrapolated per step;
* ``physics_only_steps_per_s``: the controls the look-ahead of the bench's weights applied,
  replayed in the look-ahead's own physics (``--backend``) without RMPflow or reward;
  ``rmp_and_reward_fraction`` is one minus its time over that look-ahead's
  (``lookahead_replayed_s``); ``c_replay_steps_per_s``: a bare ``mujoco.rollout`` of the same
  steps on the planning model (the physics' own cost at its solver settings),
  ``ratio_vs_c_replay`` the look-ahead against it; ``physics_constant_steps_per_s``: one
  constant control for all K and H (the profile before 2026-12-24, which barely touches
  anything);
* the ratios of the first to the others over the same simulated time (the look-ahead's
  ``K * H * S`` over its call time, against the references' steps of the scene's timestep),
  compile seconds and the number of traces.

Every timing is the median of ``--repeats`` calls after a first (compile) call, which is
dropped. ``--levers`` also times the look-ahead with 4 instead of 6 solver iterations and
with the obstacle-obstacle contact pairs removed (measurements only: the library's model is
unchanged), in the same ``--impl`` and ``--backend`` (``lever_impl``, ``lever_backend``).
``--backend warp`` steps MuJoCo Warp with its data resident on the GPU
(:mod:`rmpc_jax.physics.warp`; its buffers in ``warp_buffers``); ``--backend auto`` picks
the fastest installed and prints which. The timers live in :mod:`rmpc_jax.bench.throughput`. ``--devices N`` (0: all local devices) splits the K samples of the look-ahead and
physics-only timings over N devices (:func:`rmpc_jax.bench.throughput.shard_samples`); the planner step and the C
MuJoCo and reference timings stay on one device.
"""

from __future__ import annotations

import argparse
import json
import pathlib

# The parser reads light constants only, so that --help answers without importing JAX.
from rmpc_jax.constants import DEFAULT_SEED, DEFAULT_SUBSTEPS, IMPLS, STUDY, TABLE_FRICTIONS
from rmpc_jax.constants import PHYSICS_BACKENDS as BACKENDS


def main(argv=None) -> None:
    """Entry point."""
    p = argparse.ArgumentParser(prog="python -m experiments.bench", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--out", type=pathlib.Path, default=pathlib.Path("results/bench.json"))
    p.add_argument("--samples", type=int, nargs="+", default=None,
                   help="K per config (default 64 256; with --study the robot's K)")
    p.add_argument("--horizon", type=int, nargs="+", default=None,
                   help="H per config (default 20 30; with --study the robot's H)")
    p.add_argument("--num-objects", type=int, default=None, help="N (default 6; with --study 3)")
    p.add_argument("--robot", choices=tuple(STUDY), default="pusher",
                   help="robot kind of the development scene (random_scene(seed, robot=...))")
    p.add_argument("--study", action="store_true",
                   help="time the planner at the robot's study settings (sim_eval's defaults, "
                        "rmpc_jax.planners.defaults.STUDY: K, H, search, iterations, disturbance)")
    p.add_argument("--push-plan", action="store_true",
                   help="time the planner with its push plan (make_planner(..., push_plan=True), "
                        "sim_eval's --push-plan); the look-ahead rows are unchanged")
    p.add_argument("--substeps", type=int, default=DEFAULT_SUBSTEPS, help="S")
    p.add_argument("--lookahead-substeps", type=int, nargs="+", default=None, metavar="S_L",
                   help="the look-ahead's physics steps per control step, each of S / S_L "
                        "physics timesteps; every configuration runs at each value given, one "
                        "row each (default: S)")
    p.add_argument("--seed", type=int, default=DEFAULT_SEED, help="development scene seed")
    p.add_argument("--repeats", type=int, default=3, help="timed calls after the compile call")
    p.add_argument("--reference-samples", type=int, default=4)
    p.add_argument("--levers", action="store_true", help="also time solver/pair levers")
    p.add_argument("--impl", choices=IMPLS, default="jax",
                   help="MJX physics implementation (compile_scene(impl=...)); 'warp' needs the warp extra")
    p.add_argument("--backend", choices=(*BACKENDS, "auto"), default="mjx",
                   help="look-ahead physics: MJX, C MuJoCo on a thread pool (rmpc_jax.physics.c), "
                        "MuJoCo Warp with resident data (rmpc_jax.physics.warp), or 'auto': "
                        "the fastest installed (Warp on a GPU with warp-lang, else MJX on a GPU, "
                        "C on a CPU host), printed")
    p.add_argument("--prune-pairs", action="store_true",
                   help="plan with compile_scene(prune_obstacle_pairs=True): no obstacle-obstacle "
                        "contact pairs in the look-ahead (the C MuJoCo references keep them)")
    p.add_argument("--plan-solver", nargs="+", default=None, metavar="I,LS,TOL[,norefsafe]",
                   help="the planning model's solver settings (compile_scene(plan_solver=...), "
                        "rmpc_jax.scene.compile.PlanSolver): Newton iterations, line-search "
                        "iterations, tolerance, and ',norefsafe' to disable refsafe; one scene and "
                        "set of rows per value (default: as built, 6,10,1e-8)")
    p.add_argument("--table-friction", choices=TABLE_FRICTIONS, default="axes",
                   help="the planar model's table friction (compile_scene(table_friction=...))")
    p.add_argument("--batch-size", default="auto",
                   help="run the K rollouts in sequential batches of this size; 'auto' (default): "
                        "on CPU the largest batch that jaxlib 0.10 factorizes inline "
                        "(rollout.cpu_safe_batch), else all K at once; 'none': all K at once")
    p.add_argument("--devices", type=int, default=1,
                   help="shard the K look-ahead samples over this many local devices (0 = all)")
    args = p.parse_args(argv)
    import jax
    from tqdm import tqdm

    from rmpc_jax.bench.throughput import measure, parse_batch_size
    from rmpc_jax.physics.backend import fastest_backend
    from rmpc_jax.scene import WARP_WORLDS, compile_scene, random_scene
    from rmpc_jax.scene.compile import PlanSolver

    study = STUDY[args.robot]
    if args.samples is None:
        args.samples = [study.samples] if args.study else [64, 256]
    if args.horizon is None:
        args.horizon = [study.horizon] if args.study else [20, 30]
    if args.num_objects is None:
        args.num_objects = 3 if args.study else 6
    settings = ({"search": study.search, "disturbance": study.disturbance,
                 **({"iterations": study.iterations} if study.search == "cem" else {})}
                if args.study else {})  # fmt: skip
    if args.push_plan:
        settings["push_plan"] = True
    local = jax.local_devices()
    if not 0 <= args.devices <= len(local):
        p.error(f"--devices: must lie in [0, {len(local)}] (local devices), got {args.devices}")
    devices = local if args.devices == 0 else local[: args.devices]
    lookahead = args.lookahead_substeps or [args.substeps]
    if min(lookahead) < 1:
        p.error(f"--lookahead-substeps: must be >= 1, got {min(lookahead)}")
    for K in args.samples:
        if K % len(devices):
            p.error(f"--samples: K = {K} is not a multiple of the {len(devices)} devices")
    if len(args.samples) != len(args.horizon):
        p.error(f"--samples ({len(args.samples)} values) and --horizon ({len(args.horizon)}) "
                "pair element-wise: give as many of each")  # fmt: skip
    try:
        solvers = [PlanSolver.parse(t) for t in args.plan_solver or ["6,10,1e-8"]]
    except ValueError as e:
        p.error(f"--plan-solver: {e}")
    # No XLA flags are set: the defaults already use every core for XLA:CPU.
    try:
        scenes = [compile_scene(random_scene(args.seed, num_objects=args.num_objects,
                                             robot=args.robot),
                                prune_obstacle_pairs=args.prune_pairs, impl=args.impl,
                                table_friction=args.table_friction,
                                warp_worlds=max(WARP_WORLDS, *args.samples), plan_solver=ps)
                  for ps in solvers]  # fmt: skip
    except ValueError as e:
        p.error(str(e))
    compiled = scenes[0]
    try:
        batch_sizes = [parse_batch_size(args.batch_size, K, compiled) for K in args.samples]
    except ValueError as e:
        p.error(str(e))
    if args.backend == "auto":
        args.backend, why = fastest_backend()
        print(json.dumps({"backend": args.backend, "picked_by": "auto", "why": why}))
    print(json.dumps({"seed": args.seed, "template": compiled.template}))
    results = []
    configs = [(K, H, B, SL, c) for K, H, B in zip(args.samples, args.horizon, batch_sizes)
               for SL in lookahead for c in scenes]  # fmt: skip
    for K, H, B, SL, compiled in tqdm(configs, desc="configs", unit="config"):
        r = measure(compiled, K, H, args.substeps, args.repeats, args.reference_samples,
                    args.levers, args.seed, batch_size=B, devices=devices,
                    backend=args.backend, planner_settings=settings,
                    lookahead_substeps=SL)  # fmt: skip
        tqdm.write(json.dumps(r))
        results.append(r)
        # Written after every configuration, so a slow or interrupted run keeps what it has.
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
