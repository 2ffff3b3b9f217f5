"""Summarize ``engine_agree.py``'s lines: how often C's choice is MJX's, and what it costs.

    python docs/results/rccar_dev/engines/summarize.py OUT.jsonl [OUT.jsonl ...]
"""

import gzip
import json
import sys

import numpy as np


def main(paths):
    rows = [json.loads(line) for p in paths for line in (gzip.open(p, "rt") if p.endswith(".gz") else open(p))]
    live = [r for r in rows if not r["flat"]]
    same = [r for r in live if r["best_c"] == r["best_m"]]
    regret = np.array([r["regret"] for r in live])
    share = np.array([r["regret"] / r["span_m"] for r in live])
    differ = [r for r in live if r["best_c"] != r["best_m"]]
    scenes = sorted({r["scene"] for r in rows})
    print(f"{len(scenes)} scenes, {len(rows)} states compared, {len(rows) - len(live)} flat (MJX's K returns span < 1e-6)")
    print(f"not flat: {len(live)}; the same sample chosen in {len(same)} ({100 * len(same) / len(live):.1f} %)")
    flat_c = sum(np.ptp(r["returns_c"]) < 1e-6 for r in rows if r["flat"])
    print(f"flat states also flat in C: {flat_c} of {len(rows) - len(live)}")
    print(f"MJX return given up by C's choice (m), over the not-flat states: mean {regret.mean():.5f}, "
          f"max {regret.max():.5f}; as a share of MJX's span: mean {share.mean():.3f}, "
          f"median where they differ {np.median([r['regret'] / r['span_m'] for r in differ]) if differ else 0:.3f}")
    rc = np.concatenate([r["returns_c"] for r in live])
    rm = np.concatenate([r["returns_m"] for r in live])
    ok = np.isfinite(rc) & np.isfinite(rm)
    print(f"returns, not-flat states, {ok.sum()} of {ok.size} finite in both: |C - MJX| median "
          f"{np.median(np.abs(rc[ok] - rm[ok])):.5f} m, 90th percentile {np.percentile(np.abs(rc[ok] - rm[ok]), 90):.5f} m, "
          f"correlation {np.corrcoef(rc[ok], rm[ok])[0, 1]:.4f}")
    chance = np.mean([(max(r["returns_m"]) - np.mean(r["returns_m"])) / r["span_m"] for r in live])
    print(f"for scale, a choice at random would give up {chance:.3f} of MJX's span on average")
    esc = [r for r in live if r["escaping"]]
    print(f"escaping, not flat: {len(esc)}, same choice {sum(r['best_c'] == r['best_m'] for r in esc)}")


if __name__ == "__main__":
    main(sys.argv[1:])
