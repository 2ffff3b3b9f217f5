"""Per-block success and the collisions on jointly solved scenes of one merged run.

    python docs/results/pert500_heldout/analyze.py RUN [BLOCK]

Prints, for every method: success and mean collision ratio per block of BLOCK scenes
(default 100); against ``rmpc`` on the scenes that both solve, each one's mean collision
ratio and the episodes with a collision event; and RMPC's successes within 40, 60, 80 steps.
"""

import collections
import pathlib
import sys

import numpy as np

from rmpc_jax.study.compare import read_rows


def main(argv):
    """Print the tables of the module docstring for the run folder ``argv[0]``."""
    run, block = pathlib.Path(argv[0]), int(argv[1]) if len(argv) > 1 else 100
    path = run / "episodes.jsonl"
    rows = read_rows(path if path.exists() else run / "episodes.jsonl.gz")
    by = collections.defaultdict(dict)
    for r in rows:
        by[r["method"]][r["scene"]] = r
    print(f"per block of {block} scenes: success, mean collision ratio")
    for m, eps in by.items():
        cells = []
        for b0 in range(0, max(eps) + 1, block):
            part = [eps[s] for s in range(b0, b0 + block) if s in eps]
            if part:
                ok = sum(r["success"] for r in part)
                cr = np.mean([r["collision_ratio"] for r in part])
                cells.append(f"{b0}-{b0 + block - 1}: {ok}/{len(part)} {100 * cr:.2f} %")
        print(f"  {m:10s} " + "; ".join(cells))
    ref = by["rmpc"]
    print("on the scenes both solve: rmpc / method mean collision ratio, episodes with events")
    for m, eps in by.items():
        if m == "rmpc":
            continue
        both = [s for s in ref if s in eps and ref[s]["success"] and eps[s]["success"]]
        a = [ref[s]["collision_ratio"] for s in both]
        b = [eps[s]["collision_ratio"] for s in both]
        print(f"  {m:10s} {len(both)} scenes: {100 * np.mean(a):.2f} % / {100 * np.mean(b):.2f} %, "
              f"{sum(x > 0 for x in a)} / {sum(x > 0 for x in b)}")
    steps = [r["steps"] for r in ref.values() if r["success"]]
    print("rmpc successes within T' = 40/60/80:",
          "/".join(str(sum(s <= t for s in steps)) for t in (40, 60, 80)), f"of {len(ref)}")
    print("diverged:", {m: sum(r.get("diverged", False) for r in e.values()) for m, e in by.items()})


if __name__ == "__main__":
    main(sys.argv[1:])
