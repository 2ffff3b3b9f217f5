"""The simulation study (paper Sec. 4.2): RMPC against its baselines on held-out scenes.

Run ``python -m experiments.sim_eval`` for the quick default (a few held-out scenes of one
template, all five methods, ~4 minutes on a 2-core CPU) or ``--scenes 500`` for the full
held-out set. Results go to ``--out`` (default ``results/<timestamp>``), a folder that holds
no run yet (continue a run with ``--resume DIR``):

* ``episodes.jsonl``: one line per (scene, method), appended and flushed as soon as the
  episode (or its batch) ends; ``--resume DIR`` skips finished pairs and never duplicates;
* ``config.json``: the run's flags and the code that made its episodes (``code``: a
  fingerprint of the package's source, MuJoCo's and JAX's versions, the git commit);
  ``--resume`` refuses other code unless ``--allow-code-change`` (then kept in ``code_history``);
* ``scenes.json``: the evaluated scenes, indexed by the ``scene`` field of each line;
* ``summary.json``, ``summary.csv``: per-method success, collision ratios, recall at k%,
  diverged worlds;
* ``recall_collision.png``, ``recall_collision_success.png``, ``trajectories.png``.

The summary and figures cover every method with episodes in the folder, so a study split
over runs (``--resume DIR --methods mpc``) ends with one summary of all its methods; a
``--resume`` with nothing left to run only writes them.

Worlds: ``ideal`` steps the planning model itself in MJX (episodes batched over scenes);
``perturbed`` is C MuJoCo with free 3D objects and +-30% friction and mass, observed
through rendered point clouds and recomposition (``--no-perception``: true poses plus noise;
``--no-perception --no-pose-noise``: exact poses; ``--true-yaw``: perceived positions with the
true yaw). Each floor contact of the perturbed world takes the object's perturbed friction,
and a world ends at its success, as the ideal world does (world version 3,
``rmpc_jax.loop.host.WORLD_VERSION``; a run of an earlier version cannot be resumed).

The same flags give the same episodes on one machine, whatever ``--workers`` or ``--cluster``
and however often the run was interrupted and resumed; ``--batch`` and ``--devices`` change
the compiled shapes and may change results in the last bits (rmpc_jax/study/evaluate.py).
``--cluster ray`` runs the study as Ray tasks on a local Ray instance or a cluster of
machines (docs/architecture.md, "Studies on a cluster (Ray)").
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys
import time
from typing import TYPE_CHECKING

# The parser reads light constants only, so that --help answers without importing JAX; the
# study's modules are imported once the flags are parsed.
from rmpc_jax.constants import (
    CEM_ITERATIONS,
    CLUSTERS,
    DEFAULT_SCENES,
    DEFAULT_VARIATION,
    MAX_STEPS,
    METHODS,
    MIN_GPU_SHARE,
    STUDY,
    TABLE_FRICTIONS,
    TASK_TIMEOUT,
)
from rmpc_jax.constants import STUDY_BACKENDS as BACKENDS
from rmpc_jax.study import store

if TYPE_CHECKING:
    from rmpc_jax.study.config import EvalConfig

# Run-to-run reproducibility on GPUs: no autotuning (its timing-dependent picks change the
# kernels, hence the rounding) and no atomic scatter-adds (their order changes the sums).
DETERMINISTIC_XLA_FLAGS = "--xla_gpu_deterministic_ops=true"


def _steps(text: str) -> int | str:
    """``--steps``: a number of control steps, or ``auto``."""
    if text == "auto":
        return text
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a number of control steps or 'auto', got {text!r}") from None


def per_robot(name: str) -> str:
    """A study setting's default per robot kind, for the help (rmpc_jax.planners.defaults)."""
    return ", ".join(f"{getattr(s, name):g} ({robot})" if isinstance(getattr(s, name), float)
                     else f"{getattr(s, name)} ({robot})" for robot, s in STUDY.items())  # fmt: skip


def build_parser() -> argparse.ArgumentParser:
    """The command line."""
    p = argparse.ArgumentParser(prog="python -m experiments.sim_eval", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--scenes", type=int, default=None,
                   help=f"number of held-out scenes (default {DEFAULT_SCENES}, quick run; 500 = full set)")
    p.add_argument("--scenes-file", type=pathlib.Path, default=None,
                   help="JSON list of version-1 scenes instead of random held-out scenes")
    p.add_argument("--scene-seeds", default=None, metavar="A:B|FILE",
                   help="the random scenes of these seeds instead of the held-out ones: A:B "
                        "(seeds A..B-1) or a JSON list of seeds, e.g. development seeds by "
                        "stratum from experiments.strata")
    p.add_argument("--methods", default=",".join(METHODS), help="comma-separated subset of " + ",".join(METHODS))
    p.add_argument("--seed", type=int, default=0,
                   help="planner PRNG seed (and the perturbed worlds'), in [0, 2**32)")
    p.add_argument("--num-objects", type=int, default=3, help="objects per random scene, target included")
    p.add_argument("--robot", default="pusher", help="robot kind of random scenes (rmpc_jax.robots.ROBOTS)")
    p.add_argument("--pose-approach", action=argparse.BooleanOptionalAction, default=None,
                   help="rccar: approach the target along Reeds-Shepp paths to the pre-push pose "
                        "(rmp, rmpc; docs/rccar.md) instead of the point attractor (default: "
                        "on for the car; --no-pose-approach: the point attractor)")
    p.add_argument("--shaping", type=float, default=0.0,
                   help="rmpc: scale of the potential-based reward shaping toward the pre-push pose "
                        "(rmpc_jax/planners/rmpc_base.py; 0, the default, is the paper's reward)")
    p.add_argument("--disturbance", type=float, default=None,
                   help="rmpc: the look-ahead reward's weight of the obstacles' motion "
                        f"(rmpc_jax.physics.rollout.reward; 1 is the paper's; default: {per_robot('disturbance')})")
    p.add_argument("--escape-after", type=int, default=None,
                   help="rmpc --search sample, rccar: after this many control steps with the "
                        "target still and the car near it, back off to a pose further behind "
                        "and come in again (rmpc_jax/planners/sample.py; 0: off; default: "
                        f"{per_robot('escape_after')})")
    p.add_argument("--push-plan", action=argparse.BooleanOptionalAction, default=False,
                   help="rmpc, rmp and mpc: push toward the sub-goals of a plan of push legs "
                        "round the obstacles, made every step (rmpc_jax/planners/push_plan.py; "
                        "default off)")
    p.add_argument("--reposition", action=argparse.BooleanOptionalAction, default=False,
                   help="with --push-plan, the car: drive through a via pose where the direct "
                        "approach to the pre-push pose collides or reverses (rmpc_jax/rmp/via.py; "
                        "default off)")
    p.add_argument("--tie-break", action=argparse.BooleanOptionalAction, default=False,
                   help="rmpc --search sample: rank samples whose look-ahead returns tie by how "
                        "near their last state is to the pre-push pose (with --push-plan, that "
                        "of the plan's next push) instead of taking the fixed weights "
                        "(rmpc_jax/planners/sample.py; default off)")
    p.add_argument("--hold", type=float, default=None,
                   help="rmpc --search sample: draw the last step's winning weights again and "
                        "keep them unless a sample's return beats theirs by more than this "
                        "(m of discounted return; rmpc_jax/planners/sample.py; default off)")
    p.add_argument("--samples", type=int, default=None,
                   help=f"K, samples per planning step (rmpc, mpc); default: {per_robot('samples')}")
    p.add_argument("--horizon", type=int, default=None,
                   help=f"H, look-ahead control steps (rmpc, mpc); default: {per_robot('horizon')}")
    p.add_argument("--search", choices=("cem", "sample"), default=None,
                   help="rmpc: 'cem', a warm-started cross-entropy refinement of the weights, "
                        "--iterations look-aheads of K per step; 'sample': the paper's K "
                        f"independent draws, one look-ahead per step; default: {per_robot('search')}")
    p.add_argument("--iterations", type=int, default=None,
                   help=f"rmpc --search cem: look-aheads of K per step (default {CEM_ITERATIONS})")
    p.add_argument("--elites", type=int, default=None,
                   help="rmpc --search cem: the best samples that refit the distribution "
                        "(default max(2, K // 8))")
    p.add_argument("--variants", type=int, default=1,
                   help="rmpc: imagine each sample in G model variants whose objects' friction "
                        "and mass are scaled within 1 +- --variation (robust RMPC; 1 = plain)")
    p.add_argument("--variation", type=float, default=DEFAULT_VARIATION,
                   help="robust rmpc: relative range of the variants' friction and mass")
    p.add_argument("--quantile", type=float, default=None,
                   help="robust rmpc: score a sample by this quantile of its G returns "
                        "(default: their mean)")
    p.add_argument("--steps", type=_steps, default="auto",
                   help="T, control steps per episode (0.1 s each), or 'auto' (default): each "
                        "scene's own budget from its path length, at least 80 steps for the "
                        "pusher and 450 for the car (rmpc_jax.study.budget.auto_steps); at "
                        f"most {MAX_STEPS} either way")
    p.add_argument("--world", choices=("ideal", "perturbed"), default="ideal")
    p.add_argument("--perception", action=argparse.BooleanOptionalAction, default=None,
                   help="perturbed world: rebuild the planner's scene from rendered, recomposed "
                        "point clouds (default on there; --no-perception: true poses plus "
                        "5 mm / 2 deg noise)")
    p.add_argument("--true-yaw", action="store_true",
                   help="perturbed world with perception: the perceived positions with the "
                        "world's true yaw (the perception ablation)")
    p.add_argument("--pose-noise", action=argparse.BooleanOptionalAction, default=True,
                   help="perturbed world with --no-perception: true poses plus 5 mm / 2 deg "
                        "noise (default), or exact poses (--no-pose-noise)")
    p.add_argument("--table-friction", choices=TABLE_FRICTIONS, default="axes",
                   help="the planar model's table friction: per slide axis (default) or in four "
                        "directions, so that objects slide sideways as in the 3D world (the "
                        "planner's look-ahead; in the ideal world the world's too)")
    p.add_argument("--batch", type=int, default=1,
                   help="scenes per batched episode call (0 = all scenes of a template at once)")
    p.add_argument("--workers", type=int, default=1,
                   help="run the (method, template) units in this many processes at once, e.g. "
                        "to overlap compilation on a many-core GPU host; they append to one "
                        "episodes.jsonl under a file lock")
    p.add_argument("--part", default=None, help=argparse.SUPPRESS)  # "I/P/N": one of --workers' processes
    p.add_argument("--cluster", choices=CLUSTERS, default="local",
                   help="who runs the episodes: 'local' (this process, or --workers processes) "
                        "or 'ray': Ray tasks, each a chunk of one (method, template) unit's "
                        "scenes, on a local Ray instance or the cluster at --address; this "
                        "process alone writes the folder (needs pip install -e \".[cluster]\")")
    p.add_argument("--address", default=None,
                   help="--cluster ray: the Ray cluster to join, 'auto' (the one this machine "
                        "belongs to), HOST:PORT or ray://HOST:PORT (default: start a local one)")
    p.add_argument("--gpus-per-task", type=float, default=None,
                   help="--cluster ray: the GPU share each task asks for, at least "
                        f"{MIN_GPU_SHARE:g} (default 0.25 where the cluster has GPUs, so that four "
                        "chunks share a GPU; 0: CPU tasks)")
    p.add_argument("--ship-code", action="store_true",
                   help="--cluster ray: ship this checkout's rmpc_jax/ and assets/ to the "
                        "workers (a Ray runtime_env working_dir) instead of relying on the same "
                        "code installed on every machine; a task of other code fails its chunk")
    p.add_argument("--task-timeout", type=float, default=TASK_TIMEOUT, metavar="S",
                   help="--cluster ray: cancel a chunk, and list it as failed, when S seconds "
                        f"pass with no row from it (default {TASK_TIMEOUT:g}: 4 h; a row comes "
                        "as each batch ends, the first after its compilation)")
    p.add_argument("--fail-fast", action="store_true",
                   help="--cluster ray: stop at the first chunk that fails for good and cancel "
                        "the others (default: run every chunk, then list the failed ones)")
    p.add_argument("--devices", type=int, default=None,
                   help="shard each batch of scenes over this many local devices (default 1; "
                        "0 = all); the batch is rounded up to a multiple of it")
    p.add_argument("--single-template", action=argparse.BooleanOptionalAction, default=None,
                   help="keep only held-out scenes of the first scene's template "
                        "(default: on for the quick run, off with --scenes/--scenes-file)")
    p.add_argument("--backend", choices=BACKENDS, default="auto",
                   help="look-ahead physics of rmpc, mpc and open_loop: MJX, C MuJoCo on a "
                        "thread pool (rmpc_jax.physics.c; faster on CPU hosts), or MuJoCo Warp "
                        "with resident data (warp-lang, a GPU, --batch 1); auto: the fastest "
                        "installed, said at the start")
    p.add_argument("--lookahead-substeps", type=int, default=None,
                   help="physics steps per 0.1 s control step in the look-ahead of rmpc, mpc "
                        "and open_loop, each of 0.1 s / this (default: the worlds' 5 of 0.02 s); "
                        "3 steps of 1/30 s make the pusher's study step ~1.3x faster, with more "
                        "collisions on development scenes (docs/benchmarks.md)")
    p.add_argument("--plan-solver", default=None, metavar="I,LS,TOL[,norefsafe]",
                   help="the planning model's solver settings in the look-ahead of rmpc, mpc and "
                        "open_loop (compile_scene(plan_solver=...)): Newton iterations, line-search "
                        "iterations, tolerance, ',norefsafe' to keep the contacts' time constant at "
                        "a longer --lookahead-substeps timestep (default: as built, 6,10,1e-8); "
                        "the worlds keep theirs")
    p.add_argument("--prune-pairs", action="store_true",
                   help="plan without obstacle-obstacle contact pairs (compile_scene("
                        "prune_obstacle_pairs=True): ~1.5x faster look-aheads on CPU); the worlds keep them")
    p.add_argument("--out", type=pathlib.Path, default=None,
                   help="output folder, one that holds no run yet (default results/<timestamp>)")
    p.add_argument("--resume", type=pathlib.Path, default=None, help="continue the run in this folder")
    p.add_argument("--allow-code-change", action="store_true",
                   help="resume a run whose config.json records other code than this "
                        "(rmpc_jax.study.provenance): only for a change that keeps the "
                        "episodes as they were; recorded in config.json's code_history")
    p.add_argument("--deterministic", action=argparse.BooleanOptionalAction, default=True,
                   help=f"GPU: run XLA with {DETERMINISTIC_XLA_FLAGS} (no autotuning, no atomic "
                        "scatter-adds), so that a rerun gives the same episodes (default on; "
                        "no effect on CPU; none on --backend warp either, whose kernels "
                        "accumulate with atomics: name --backend mjx for identical GPU reruns)")
    return p


def parse_args(argv=None) -> tuple[EvalConfig, bool]:
    """The study that the command line asks for, and ``--deterministic``.

    Exits with a usage error for bad flags.
    """
    p = build_parser()
    args = p.parse_args(argv)
    from rmpc_jax.study.config import EvalConfig, parse_scene_seeds

    if args.resume is not None:
        # Resuming restores the run's own flags; flags given again must agree (run_study).
        try:
            saved = store.read_config(args.resume)
        except ValueError as e:
            p.error(str(e))
        p.set_defaults(**store.saved_flags(saved))
        args = p.parse_args(argv)
    flags = vars(args)
    deterministic = flags.pop("deterministic")
    flags["methods"] = tuple(m for m in args.methods.split(",") if m)
    if isinstance(args.scene_seeds, str):  # as typed; a resumed run's saved list as it is
        try:
            flags["scene_seeds"] = parse_scene_seeds(args.scene_seeds)
        except ValueError as e:
            p.error(str(e))
    if args.part is not None:
        try:
            flags["part"] = tuple(int(x) for x in args.part.split("/"))
        except ValueError:
            p.error(f"--part: expected I/P or I/P/N with 0 <= I < P, got {args.part!r}")
    try:
        cfg = EvalConfig.from_flags(**flags)
        if cfg.run.resume is None and cfg.run.out is not None:
            store.check_new_folder(cfg.run.out)
    except ValueError as e:
        p.error(str(e))
    return cfg, deterministic


def main(argv=None) -> None:
    """Entry point."""
    argv = sys.argv[1:] if argv is None else list(argv)
    cfg, deterministic = parse_args(argv)  # JAX's backend is not up yet: XLA_FLAGS still apply
    flags = os.environ.get("XLA_FLAGS", "")
    if deterministic and DETERMINISTIC_XLA_FLAGS not in flags:
        os.environ["XLA_FLAGS"] = f"{flags} {DETERMINISTIC_XLA_FLAGS}".strip()
    from rmpc_jax.study.config import ConfigError
    from rmpc_jax.study.evaluate import run_study

    t0 = time.time()
    try:
        run_study(cfg, command=[sys.executable, "-m", "experiments.sim_eval", *argv])
    except ConfigError as e:  # a usage error found once the run's folder is read
        print(f"sim_eval: error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    print(f"sim_eval: done in {time.time() - t0:.0f} s", file=sys.stderr)


if __name__ == "__main__":
    main()
