r"""Scene seeds by stratum: is the target's straight push to the goal clear, or blocked?

The push-plan studies (docs/results.md) split scenes by one property of the scene at its
start, :func:`rmpc_jax.scene.geometry.straight_push_blocked`: "obstacle" where an obstacle
overlaps the target's straight sweep to the goal, else "clear". This command draws the
first seeds of each stratum from a seed range, for ``sim_eval --scene-seeds``::

    python -m experiments.strata --robot rccar --seeds 0:1000 --obstacle 120 --clear 40 \\
        --out car_dev.json
    python -m experiments.sim_eval --robot rccar --scene-seeds car_dev.json ...

``--out`` holds the seeds (obstacle stratum first, then clear), a JSON list that
``--scene-seeds`` reads; ``--strata`` the stratum of every seed drawn, as
``{"seed": "obstacle" | "clear"}``. Development work draws from
:data:`rmpc_jax.scene.DEV_SEEDS` only.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

STRATA = ("obstacle", "clear")


def stratum(scene) -> str:
    """``"obstacle"`` or ``"clear"`` (module docstring)."""
    from rmpc_jax.scene.geometry import straight_push_blocked

    return STRATA[0] if straight_push_blocked(scene) else STRATA[1]


def draw(robot: str, num_objects: int, seeds: range, wanted: dict[str, int]) -> dict[int, str]:
    """The first ``wanted[s]`` seeds of each stratum ``s`` in ``seeds``, with their strata.

    Raises:
      ValueError: the range runs out before every stratum has its count.
    """
    from rmpc_jax.scene import random_scene

    got: dict[int, str] = {}
    counts = dict.fromkeys(STRATA, 0)
    for seed in seeds:
        if all(counts[s] >= wanted.get(s, 0) for s in STRATA):
            break
        s = stratum(random_scene(seed, num_objects=num_objects, robot=robot))
        if counts[s] < wanted.get(s, 0):
            got[seed], counts[s] = s, counts[s] + 1
    short = {s: counts[s] for s in STRATA if counts[s] < wanted.get(s, 0)}
    if short:
        raise ValueError(f"--seeds: {seeds.start}:{seeds.stop} holds only {short} of {wanted}")
    return got


def main(argv=None) -> None:
    """Entry point."""
    p = argparse.ArgumentParser(prog="python -m experiments.strata", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--robot", default="pusher", help="robot kind of the random scenes")
    p.add_argument("--num-objects", type=int, default=3, help="objects per scene, target included")
    p.add_argument("--seeds", default="0:1000", metavar="A:B", help="the seed range to draw from")
    p.add_argument("--obstacle", type=int, default=0, help="seeds wanted of the obstacle stratum")
    p.add_argument("--clear", type=int, default=0, help="seeds wanted of the clear stratum")
    p.add_argument("--out", type=pathlib.Path, required=True, help="JSON list of the seeds")
    p.add_argument("--strata", type=pathlib.Path, default=None, help="JSON {seed: stratum}")
    args = p.parse_args(argv)
    try:
        a, b = (int(x) for x in args.seeds.split(":"))
    except ValueError:
        p.error(f"--seeds: expected A:B, got {args.seeds!r}")
    if not 0 <= a < b:
        p.error(f"--seeds: expected 0 <= A < B, got {args.seeds!r}")
    for name in STRATA:
        if getattr(args, name) < 0:
            p.error(f"--{name}: must be >= 0")
    if args.obstacle + args.clear == 0:
        p.error("--obstacle, --clear: ask for at least one seed")
    try:
        got = draw(args.robot, args.num_objects, range(a, b),
                   {"obstacle": args.obstacle, "clear": args.clear})  # fmt: skip
    except ValueError as e:
        p.error(str(e))
    seeds = [s for name in STRATA for s in got if got[s] == name]
    args.out.write_text(json.dumps(seeds) + "\n")
    if args.strata is not None:
        args.strata.write_text(json.dumps({str(s): got[s] for s in seeds}, indent=0) + "\n")
    print(f"strata: {len(seeds)} seeds ({args.obstacle} obstacle, {args.clear} clear) of "
          f"{args.seeds} -> {args.out}", file=sys.stderr)  # fmt: skip


if __name__ == "__main__":
    main()
