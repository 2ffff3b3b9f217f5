"""Paired tests of two methods on the same scenes: McNemar's exact test and Wilcoxon's signed rank.

:mod:`rmpc_jax.analysis.compare` runs them on the episodes of study runs.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.stats import binomtest, wilcoxon


def mcnemar_exact(only_a: int, only_b: int) -> float:
    """Two-sided exact McNemar p-value from the discordant counts.

    Args:
      only_a: scenes where the first method succeeded and the second did not.
      only_b: scenes where the second succeeded and the first did not.

    Returns:
      The binomial test of ``only_a`` out of ``only_a + only_b`` at 1/2; 1 with no discordant
      scene.
    """
    for name, v in (("only_a", only_a), ("only_b", only_b)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise ValueError(f"{name}: must be an integer >= 0, got {v!r}")
    n = int(only_a) + int(only_b)
    return float(binomtest(int(only_a), n, 0.5).pvalue) if n else 1.0


def wilcoxon_paired(a: Sequence[float], b: Sequence[float]) -> float:
    """Two-sided Wilcoxon signed-rank p-value of paired values (S,) and (S,).

    Pairs with no difference are left out (Wilcoxon's original treatment); 1 when every
    pair is equal.
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"a, b: paired values need one shape (S,), got {a.shape} and {b.shape}")
    d = a - b
    d = d[d != 0]
    return float(wilcoxon(d).pvalue) if d.size else 1.0
