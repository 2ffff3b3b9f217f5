"""Render one closed-loop episode from above as a GIF: ``python -m experiments.render_episode``.

Example::

    python -m experiments.render_episode --scene scene.json --method rmpc --out episode.gif

The planner drives the MJX planning model of the scene (``--scene``: a version-1 scene JSON;
either robot kind) for up to ``--steps`` control steps, stopping at success. Each frame is a
matplotlib top-down drawing: workspace, goal disc, object footprints (target red), the
robot (the RC car with its bumper and steered front wheels), and the paths of the target
and of the robot's control point so far. With ``--lookahead`` (``rmpc`` only) it overlays
the K imagined control-point paths of that step's look-ahead (the paper's look-ahead motion
field), the winning one in green. No OpenGL is needed: frames go through matplotlib's
Pillow writer. Beside the GIF it writes ``<out stem>.summary.json`` with the episode's statistics.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

# The parser reads light constants only, so that --help answers without importing JAX.
from rmpc_jax.constants import CEM_ITERATIONS, METHODS, TABLE_FRICTIONS

LOOKAHEAD_SEARCH = "--lookahead: shows the draws of --search sample only"


def parse_args(argv=None) -> argparse.Namespace:
    """Command-line arguments."""
    p = argparse.ArgumentParser(
        prog="python -m experiments.render_episode",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--scene", type=pathlib.Path, required=True, help="version-1 scene JSON file")
    p.add_argument("--method", default="rmpc", choices=METHODS)
    p.add_argument(
        "--out",
        type=pathlib.Path,
        default=pathlib.Path("episode.gif"),
        help="output GIF (a .summary.json is written beside it)",
    )
    p.add_argument("--steps", type=int, default=80, help="T, control steps (0.1 s each)")
    p.add_argument("--samples", type=int, default=None,
                   help="K (rmpc, mpc, open_loop; default: the scene's robot's, as sim_eval's)")
    p.add_argument("--horizon", type=int, default=None, help="H (rmpc, mpc), as --samples")
    p.add_argument("--search", choices=("cem", "sample"), default=None,
                   help="rmpc: the search over the weights, as sim_eval's --search")
    p.add_argument("--iterations", type=int, default=None,
                   help="rmpc --search cem: look-aheads per step (default: the robot's with its "
                        f"own search, else {CEM_ITERATIONS})")
    p.add_argument("--disturbance", type=float, default=None,
                   help="rmpc: the reward's weight of the obstacles' motion, as sim_eval's")
    p.add_argument("--table-friction", choices=TABLE_FRICTIONS, default="axes",
                   help="the planar model's table friction, as sim_eval's")
    p.add_argument("--seed", type=int, default=0, help="planner PRNG seed")
    p.add_argument("--fps", type=int, default=10, help="frames per second (10 = real time)")
    p.add_argument(
        "--lookahead",
        action="store_true",
        help="rmpc: overlay the K look-ahead rollouts of every step",
    )
    args = p.parse_args(argv)
    if args.lookahead and args.method != "rmpc":
        p.error("--lookahead: only for --method rmpc")
    if args.lookahead and args.search == "cem":
        p.error(LOOKAHEAD_SEARCH)
    if args.search == "sample" and args.iterations not in (None, 1):
        p.error("--iterations: only for --search cem")
    if args.steps < 1:
        p.error(f"--steps: must be >= 1, got {args.steps}")
    if args.disturbance is not None and not args.disturbance >= 0.0:
        p.error(f"--disturbance: must be >= 0, got {args.disturbance}")
    return args


def robot_settings(args: argparse.Namespace, robot: str) -> argparse.Namespace:
    """``args`` with the study settings of ``robot`` (rmpc_jax.planners.defaults) filled in.

    Raises:
      SystemExit: (2, a usage error) ``--lookahead`` with the robot's search ``cem``.
    """
    from rmpc_jax.planners.defaults import planner_defaults

    out = argparse.Namespace(**vars(args))
    names = ("samples", "horizon", "search", "iterations", "disturbance")
    given = {n: getattr(out, n) for n in names if getattr(out, n) is not None}
    for name, value in planner_defaults(robot, "rmpc", given).items():
        if name in names:  # not the escape, which the recorded episode does not run
            setattr(out, name, value)
    if out.lookahead and out.search != "sample":
        print(f"python -m experiments.render_episode: error: {LOOKAHEAD_SEARCH} (pass it)",
              file=sys.stderr)  # fmt: skip
        raise SystemExit(2)
    return out


def main(argv=None) -> None:
    """Run the episode, write the GIF and the JSON summary."""
    args = parse_args(argv)
    from rmpc_jax.analysis.render import episode_summary, record_episode, render_gif, summary_path
    from rmpc_jax.scene import Scene, compile_scene
    from rmpc_jax.study.methods import search_config

    if summary_path(args.out).resolve() == args.scene.resolve():
        raise SystemExit(f"--out: its summary {summary_path(args.out)} would overwrite --scene")
    compiled = compile_scene(Scene.from_json(args.scene.read_text()),
                             table_friction=args.table_friction)  # fmt: skip
    args = robot_settings(args, compiled.scene.robot.kind)
    search = ({**search_config(args.search, args.iterations), "disturbance": args.disturbance}
              if args.method == "rmpc" else {})  # fmt: skip
    log, qs, us, looks = record_episode(compiled, args.method, args.steps, args.samples,
                                        args.horizon, args.seed, args.lookahead,
                                        search=search)  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    title = f"{args.method} / {compiled.scene.robot.kind}"
    render_gif(compiled, qs, us, looks, args.out, args.fps, title)
    summary = episode_summary(log, str(args.scene), args.method, compiled.scene.robot.kind)
    summary_path(args.out).write_text(json.dumps(summary, indent=2))
    print(f"wrote {args.out}: {json.dumps(summary)}")


if __name__ == "__main__":
    main()
