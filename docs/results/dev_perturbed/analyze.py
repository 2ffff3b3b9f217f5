"""Success, collision ratio and paired McNemar tests of the perturbed-world development runs.

Usage (from the repository root): python docs/results/dev_perturbed/analyze.py DIR...
Each DIR holds one sim_eval run's episodes.jsonl (or episodes.jsonl.gz) of one method on
the same scenes file; the first DIR is the reference of the paired tests (exact two-sided
McNemar: a binomial test on the discordant scenes).
"""

import gzip
import json
import pathlib
import sys

import numpy as np
from scipy.stats import binomtest


def rows(folder: pathlib.Path) -> dict:
    path = folder / "episodes.jsonl"
    text = path.read_text() if path.exists() else gzip.open(folder / "episodes.jsonl.gz", "rt").read()
    return {r["scene"]: r for r in map(json.loads, text.splitlines()) if r}


runs = {pathlib.Path(d).name: rows(pathlib.Path(d)) for d in sys.argv[1:]}
ref_name = next(iter(runs))
ref = runs[ref_name]
print(f"{'run':18s} {'n':>3s} {'success':>8s} {'coll.mean':>9s} {'final.d':>8s}  vs {ref_name}: +/- p")
for name, r in runs.items():
    scenes = sorted(set(r) & set(ref))
    ok = np.array([r[s]["success"] for s in scenes], bool)
    base = np.array([ref[s]["success"] for s in scenes], bool)
    coll = np.mean([r[s]["collision_ratio"] for s in scenes])
    dist = np.mean([r[s]["final_distance"] for s in scenes])
    b, c = int(np.sum(ok & ~base)), int(np.sum(~ok & base))
    p = binomtest(b, b + c).pvalue if b + c else 1.0
    print(f"{name:18s} {len(scenes):3d} {ok.mean():8.3f} {coll:9.3f} {dist:8.3f}  {b}/{c} p={p:.3g}")
