"""Paired comparison of sim_eval runs on the same scenes (by scene, one method), pooled over pairs.

usage: python pair_runs.py BASE OTHER [BASE2 OTHER2 ...]   (run folders; episodes.jsonl[.gz])
Prints success, the discordant scenes and the exact McNemar p, mean final distance,
collision ratio, time and steps per episode, and successes within T' steps.
"""
import gzip
import json
import pathlib
import sys

import numpy as np
from scipy.stats import binomtest


def rows(folder):
    d = pathlib.Path(folder)
    p = d / "episodes.jsonl"
    f = open(p) if p.exists() else gzip.open(d / "episodes.jsonl.gz", "rt")
    return {r["scene"]: r for r in map(json.loads, f) if r["method"] == "rmpc"}


args = sys.argv[1:]
assert args and len(args) % 2 == 0, "give BASE OTHER pairs"
A, B = [], []
for base, other in zip(args[::2], args[1::2]):
    a, b = rows(base), rows(other)
    assert sorted(a) == sorted(b), "not the same scenes"
    A += [a[k] for k in sorted(a)]
    B += [b[k] for k in sorted(a)]
sa = np.array([r["success"] for r in A])
sb = np.array([r["success"] for r in B])
oa, ob = int((sa & ~sb).sum()), int((~sa & sb).sum())
p = binomtest(oa, oa + ob, 0.5).pvalue if oa + ob else 1.0
mean = lambda R, k: np.mean([r[k] for r in R])  # noqa: E731
print(f"n={len(A)} base {sa.sum()} other {sb.sum()} only base {oa} only other {ob} exact McNemar p={p:.3g}")
print(f"final {mean(A, 'final_distance'):.3f}/{mean(B, 'final_distance'):.3f} m, collision ratio "
      f"{mean(A, 'collision_ratio'):.4f}/{mean(B, 'collision_ratio'):.4f}, s/episode "
      f"{mean(A, 'wall_s'):.1f}/{mean(B, 'wall_s'):.1f}, steps {mean(A, 'steps'):.0f}/{mean(B, 'steps'):.0f}")
print("within T':", ", ".join(
    f"{T}: {sum(r['success'] and r['steps'] <= T for r in A)}/{sum(r['success'] and r['steps'] <= T for r in B)}"
    for T in (100, 150, 200, 250, 300, 350, 400, 450)))
