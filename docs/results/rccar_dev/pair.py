"""Paired comparison of two dev_eval.py runs on the same scenes: success, final distance, McNemar.

usage: python pair.py BASE.npz OTHER.npz [BASE2.npz OTHER2.npz ...]  (pairs of runs; pooled)
"""
import sys

import numpy as np
from scipy.stats import binomtest

args = sys.argv[1:]
assert len(args) % 2 == 0, "give BASE OTHER pairs"
sa, sb, fa, fb = [], [], [], []
for base, other in zip(args[::2], args[1::2]):
    za, zb = np.load(base), np.load(other)
    n = sum(1 for k in za.files if k.startswith("success_"))
    assert n == sum(1 for k in zb.files if k.startswith("success_")), "not the same scenes"
    sa += [bool(za[f"success_{i}"]) for i in range(n)]
    sb += [bool(zb[f"success_{i}"]) for i in range(n)]
    fa += [float(za[f"final_{i}"]) for i in range(n)]
    fb += [float(zb[f"final_{i}"]) for i in range(n)]
sa, sb = np.array(sa), np.array(sb)
only_a, only_b = int(np.sum(sa & ~sb)), int(np.sum(~sa & sb))
p = binomtest(only_a, only_a + only_b, 0.5).pvalue if only_a + only_b else 1.0
print(f"n={len(sa)} base {sa.sum()} other {sb.sum()} only base {only_a} only other {only_b} "
      f"exact McNemar p={p:.3g} final {np.mean(fa):.3f} / {np.mean(fb):.3f} m")
print("only base:", np.flatnonzero(sa & ~sb).tolist(), "only other:", np.flatnonzero(~sa & sb).tolist())
