"""How the car's episodes end: the failure kinds and the collisions on jointly solved scenes.

    python docs/results/rccar500_ideal/analyze.py RUN [RUN ...]

Pools the episodes of the run folders (``episodes.jsonl`` or ``episodes.jsonl.gz``) and
prints, for every method: success; each failure's kind, read off its recorded paths; the
final distance of the failures; against ``rmpc`` on the scenes that both solve, each one's
mean collision ratio and the episodes with a collision event; and RMPC's successes within
100, 150, ... steps up to its longest episode; for each method's failures, how many end at
the target's closest approach to the goal and what share of the distance they covered.

Failure kinds (checked in this order, per failed episode):

* ``untouched``: the target ends within 1 cm of where it started;
* ``pushing``: the target still travels more than 3 cm over the last 100 steps (slow, the
  budget ran out);
* ``shuffling``: the robot's position spans less than 0.3 m in x and in y over the last 150
  steps, the target still (stalled at the hand-over to pushing);
* ``roaming``: the rest (the target was moved, the robot drives about without pushing it).
"""

import collections
import json
import pathlib
import sys

import numpy as np

from rmpc_jax.study.compare import read_rows

KINDS = ("untouched", "pushing", "shuffling", "roaming")


def failure_kind(row: dict) -> str:
    """The kind of a failed episode (module docstring)."""
    target, robot = np.asarray(row["target_path"]), np.asarray(row["robot_path"])
    if np.linalg.norm(target[-1] - target[0]) < 0.01:
        return "untouched"
    if np.linalg.norm(np.diff(target[-100:], axis=0), axis=1).sum() > 0.03:
        return "pushing"
    if np.ptp(robot[-150:], axis=0).max() < 0.3:
        return "shuffling"
    return "roaming"


def main(argv):
    """Print the tables of the module docstring for the run folders in ``argv``."""
    by = collections.defaultdict(dict)
    goals = {}
    for run in map(pathlib.Path, argv):
        path = run / "episodes.jsonl"
        scenes = json.loads((run / "scenes.json").read_text())
        for r in read_rows(path if path.exists() else run / "episodes.jsonl.gz"):
            by[r["method"]][r["scene"]] = r
            g = scenes[r["scene"]]["goal"]
            goals[r["scene"]] = np.array([g["x"], g["y"]])
    print("method: success; failures by kind; failures' final distance (median, < 0.15 m)")
    for m, eps in by.items():
        fails = [r for r in eps.values() if not r["success"]]
        kinds = collections.Counter(failure_kind(r) for r in fails)
        fd = np.array([r["final_distance"] for r in fails])
        med = f"{np.median(fd):.3f} m" if len(fd) else "-"
        print(f"  {m:10s} {len(eps) - len(fails)}/{len(eps)}; "
              + ", ".join(f"{k} {kinds[k]}" for k in KINDS)
              + f"; {med}, {(fd < 0.15).sum()}")
    print("failures: ending at the target's closest approach to the goal (within 1 cm); "
          "share of the start distance covered (median, quartiles)")
    for m, eps in by.items():
        fails = [r for r in eps.values() if not r["success"]]
        if not fails:
            continue
        d = [np.linalg.norm(np.asarray(r["target_path"]) - goals[r["scene"]], axis=1) for r in fails]
        closest = sum(x[-1] - x.min() < 0.01 for x in d)
        share = np.percentile([1 - x[-1] / x[0] for x in d], [50, 25, 75])
        print(f"  {m:10s} {closest} of {len(fails)}; {share[0]:.2f} ({share[1]:.2f}-{share[2]:.2f})")
    if "rmpc" not in by:
        return
    ref = by["rmpc"]
    print("on the scenes both solve: rmpc / method mean collision ratio, episodes with events")
    for m, eps in by.items():
        if m == "rmpc":
            continue
        both = [s for s in eps if s in ref and eps[s]["success"] and ref[s]["success"]]
        if not both:
            print(f"  {m:10s} 0 scenes")
            continue
        cr = [np.mean([d[s]["collision_ratio"] for s in both]) * 100 for d in (ref, eps)]
        ev = [sum(d[s]["collision_events"] > 0 for s in both) for d in (ref, eps)]
        print(f"  {m:10s} {len(both)} scenes: {cr[0]:.2f} % / {cr[1]:.2f} %, {ev[0]} / {ev[1]}")
    steps = np.array([r["steps"] for r in ref.values() if r["success"]])
    grid = range(100, max(r["steps"] for r in ref.values()) + 1, 50)
    print("rmpc successes within T' = " + "/".join(map(str, grid)) + ": "
          + "/".join(str(int((steps <= t).sum())) for t in grid) + f" of {len(ref)}")


if __name__ == "__main__":
    main(sys.argv[1:])
