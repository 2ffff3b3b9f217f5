"""Success, collision ratio and paired tests of the disturbance-weight development runs.

Usage (from the repository root): python docs/results/disturbance_dev/analyze.py FILE...
Each FILE is one compare.py output (one config) on the same scenes file; the first is the
reference. Success: exact two-sided McNemar (a binomial test on the discordant scenes).
Collision ratio: two-sided Wilcoxon signed-rank test on the paired per-scene ratios (scenes
where both are equal drop out), and the number of scenes with any collision event.
"""

import json
import sys

import numpy as np
from scipy.stats import binomtest, wilcoxon


def rows(path: str) -> dict:
    return {r["scene"]: r for r in map(json.loads, open(path).read().splitlines()) if r}


runs = {path: rows(path) for path in sys.argv[1:]}
ref_name = next(iter(runs))
ref = runs[ref_name]
print(f"{'run':24s} {'n':>3s} {'success':>8s} {'coll.mean':>9s} {'with coll.':>10s} {'final.d':>8s}"
      f"  vs first: success +/- p, collision p")
for name, r in runs.items():
    scenes = sorted(set(r) & set(ref))
    ok = np.array([r[s]["success"] for s in scenes], bool)
    base = np.array([ref[s]["success"] for s in scenes], bool)
    coll = np.array([r[s]["collision_ratio"] for s in scenes])
    coll_ref = np.array([ref[s]["collision_ratio"] for s in scenes])
    dist = np.mean([r[s]["final_distance"] for s in scenes])
    b, c = int(np.sum(ok & ~base)), int(np.sum(~ok & base))
    p = binomtest(b, b + c).pvalue if b + c else 1.0
    diff = coll - coll_ref
    pc = wilcoxon(diff[diff != 0]).pvalue if np.any(diff != 0) else 1.0
    print(f"{name:24s} {len(scenes):3d} {ok.mean():8.3f} {coll.mean():9.4f} {int(np.sum(coll > 0)):10d} "
          f"{dist:8.3f}  {b}/{c} p={p:.3g}, p={pc:.3g}")
