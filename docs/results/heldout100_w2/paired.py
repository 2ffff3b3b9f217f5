"""Paired comparison of RMPC with disturbance weight 2 (this run) and 1 (ideal100_cem) on the
held-out scenes that both ran. Usage (repository root):
python docs/results/heldout100_w2/paired.py docs/results/heldout100_w2/episodes.jsonl.gz \
    docs/results/ideal100_cem/episodes.jsonl.gz
Success: exact McNemar test; collision ratio: Wilcoxon signed-rank test on the paired ratios."""
import gzip
import json
import sys

import numpy as np
from scipy.stats import binomtest, wilcoxon


def load(path):
    with (gzip.open if path.endswith(".gz") else open)(path, "rt") as f:
        return {r["seed"]: r for r in map(json.loads, f) if r.get("method") == "rmpc"}


new, old = load(sys.argv[1]), load(sys.argv[2])
seeds = sorted(set(new) & set(old))
a, b = [new[s] for s in seeds], [old[s] for s in seeds]
ok_a = np.array([r["success"] for r in a]); ok_b = np.array([r["success"] for r in b])
ca = np.array([r["collision_ratio"] for r in a]); cb = np.array([r["collision_ratio"] for r in b])
only_a, only_b = int(np.sum(ok_a & ~ok_b)), int(np.sum(ok_b & ~ok_a))
p = binomtest(only_a, only_a + only_b).pvalue if only_a + only_b else 1.0
d = ca - cb
pc = wilcoxon(d[d != 0]).pvalue if np.any(d != 0) else 1.0
print(f"{len(seeds)} held-out scenes in both runs (seeds {seeds[0]}..{seeds[-1]})")
for tag, ok, c in (("w = 2 (this run)", ok_a, ca), ("w = 1 (ideal100_cem)", ok_b, cb)):
    print(f"{tag:22s}: success {ok.sum()}/{len(ok)} = {ok.mean():.3f}, mean collision ratio "
          f"{c.mean():.4f}, scenes with a collision {int(np.sum(c > 0))}")
print(f"success: w = 2 only {only_a}, w = 1 only {only_b}, McNemar exact p = {p:.2g}; "
      f"collision ratio: Wilcoxon p = {pc:.2g}")
