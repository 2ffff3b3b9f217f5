"""Paired comparison of the new RMPC (CEM x3, K=32, H=40; this run) with the 500-scene study's
episodes (docs/results/ideal500: K=32, H=15, plain RMPC, MJX look-ahead) on the same held-out
scenes. Usage: python paired.py NEW_EPISODES.jsonl OLD_COMPACT.jsonl.gz N
(N: only the first N held-out scenes, those of the new run's scenes.json)."""
import gzip, json, sys
from scipy.stats import binomtest

def load(path):
    op = gzip.open if path.endswith(".gz") else open
    with op(path, "rt") as f:
        return {(r["seed"], r["method"]): r for r in map(json.loads, f)}

new, old = load(sys.argv[1]), load(sys.argv[2])
first = int(sys.argv[3])
seeds = sorted({s for s, m in new if m == "rmpc" and s < 1_000_000 + first})
print(f"{len(seeds)} held-out scenes with a new rmpc episode")
a = [new[(s, "rmpc")] for s in seeds]
succ = sum(r["success"] for r in a)
coll = sum(r["collision_ratio"] for r in a) / len(a)
print(f"new rmpc: success {succ}/{len(a)} = {succ / len(a):.3f}, mean collision ratio {coll:.4f}, "
      f"recall@0 successful {sum(r['success'] and r['collision_ratio'] == 0 for r in a) / len(a):.3f}")
for m in ("rmpc", "rmp", "mpc", "open_loop", "direct"):
    for tag, src in (("new", new), ("old", old)):
        if m == "rmpc" and tag == "new" or not all((s, m) in src for s in seeds):
            continue
        b = [src[(s, m)] for s in seeds]
        only_a = sum(x["success"] and not y["success"] for x, y in zip(a, b))
        only_b = sum(y["success"] and not x["success"] for x, y in zip(a, b))
        p = binomtest(only_a, only_a + only_b, 0.5).pvalue if only_a + only_b else 1.0
        sb = sum(r["success"] for r in b)
        cb = sum(r["collision_ratio"] for r in b) / len(b)
        rec = {k: (sum(x["success"] and x["collision_ratio"] <= k / 100 for x in a) / len(a),
                   sum(y["success"] and y["collision_ratio"] <= k / 100 for y in b) / len(b))
               for k in (0, 5, 10)}
        print(f"vs {tag} {m:9s}: {sb}/{len(b)} = {sb / len(b):.3f} (coll {cb:.4f}); rmpc only {only_a}, "
              f"{m} only {only_b}, McNemar exact p = {p:.2g}; successful recall@0/5/10 rmpc "
              + "/".join(f"{rec[k][0]:.2f}" for k in rec) + f" vs " + "/".join(f"{rec[k][1]:.2f}" for k in rec))
