"""What the RMPflow field costs inside the look-ahead, piece by piece, against one physics step.

``python -m experiments.field_profile [--samples 1024 --num-objects 6 --repeats 5]``

Every piece is one sample's function of the look-ahead's state ``(qpos, qvel)`` and weight
vector, ``jax.jit(jax.vmap(...))`` over K: the field as the look-ahead calls it
(``planners.base.rmp_policy``: inputs, :func:`~rmpc_jax.rmp.rmp_accel`, action), its parts
(push geometry with detour and face snapping, the robot-target jet, the obstacle and carried
leaves, the pullback and solve), the reward, one ``mjx.step`` and one control step of
``substeps`` of them. For each it prints one JSON line with machine-independent counts of the
optimized XLA program and, secondary, the median wall time:

* ``flops``, ``bytes``: ``compiled.cost_analysis()``;
* ``ops``: instructions of the executed (unfused) computations, leaving out parameters,
  constants, tuples and bitcasts: on a GPU each is about one kernel launch, which is what a
  K = 1024 look-ahead spends its time on; ``fusions``: how many of them are fusions;
  ``loop_ops``: those inside loops (a control step's ``substeps`` run its loop body that many
  times, so ``ops_per_call`` counts each loop instruction once per trip where the trip count
  is static);
* ``ms``, ``min_ms``: median and fastest of ``--repeats`` calls after the compile call, on
  this machine's device.

``--horizon H`` adds the look-ahead itself (K rollouts of H control steps driven by the field,
as :func:`rmpc_jax.bench.throughput.lookahead_fn`) and ``replay``: the same rollouts driven open
loop by the actions the field chose, so the physics (contacts, solver iterations) is the
same and only the field is missing. ``field_fraction = 1 - replay / lookahead`` is then the
field's share of the look-ahead's time, with the reward in both.

The scene is the bench's (:func:`rmpc_jax.scene.random_scene` with the development seed and
``--num-objects``); the K states are its initial state with the robot moved and set moving
at random (``--seed``), and the weights :func:`~rmpc_jax.rmp.sample_weights`.
"""

from __future__ import annotations

import argparse
import json
import pathlib


def main(argv=None) -> None:
    """Entry point."""
    p = argparse.ArgumentParser(prog="python -m experiments.field_profile", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--samples", type=int, default=1024, help="K")
    p.add_argument("--num-objects", type=int, default=6, help="N")
    p.add_argument("--scene-seed", type=int, default=None, help="scene seed (the bench's)")
    p.add_argument("--seed", type=int, default=0, help="seed of the K states and weights")
    p.add_argument("--substeps", type=int, default=None, help="S (the look-ahead's default)")
    p.add_argument("--repeats", type=int, default=5,
                   help="timed calls after the compile call (0: counts only; on a CPU the "
                        "batched mjx.step of K > rollout.cpu_safe_batch can deadlock)")
    p.add_argument("--pieces", nargs="*", default=None,
                   help="names to profile (default: all; 'reward', 'mjx_step', 'control_step' "
                        "and the field's pieces)")  # fmt: skip
    p.add_argument("--horizon", type=int, default=None,
                   help="also time the look-ahead of H steps against its open-loop replay")
    p.add_argument("--batch-size", type=int, default=None,
                   help="sequential rollout batches of the look-ahead and replay")
    p.add_argument("--dump", type=pathlib.Path, default=None,
                   help="folder to write each piece's optimized HLO text into")
    args = p.parse_args(argv)

    # Imported after parsing: --help and usage errors need no JAX.
    from rmpc_jax.bench.field_profile import (
        field_setup,
        lookahead_profile,
        optimized_hlo,
        profile,
    )

    setup = field_setup(args.samples, args.num_objects, args.scene_seed, args.seed, args.substeps)
    fns = setup.fns
    names = list(fns) if not args.pieces else args.pieces
    unknown = [n for n in names if n not in fns]
    if unknown:
        p.error(f"--pieces: unknown {unknown}; known: {sorted(fns)}")
    print(json.dumps(setup.header()))
    for name in names:
        row = {"piece": name, **profile(fns[name], setup.inputs, args.repeats)}
        if args.dump is not None:
            args.dump.mkdir(parents=True, exist_ok=True)
            (args.dump / f"{name}.hlo.txt").write_text(optimized_hlo(fns[name], setup.inputs))
        print(json.dumps(row), flush=True)
    if args.horizon is not None:
        print(json.dumps(lookahead_profile(setup.compiled, setup.spec, setup.params, args.samples,
                                           args.horizon, setup.weights, args.repeats,
                                           args.batch_size)), flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
