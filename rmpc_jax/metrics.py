"""Evaluation metrics: success, collision ratio and recall at k% collision ratio.

* collision ratio of a trial = collision events / trajectory length (control steps);
* recall at k% = fraction of *all* trials whose collision ratio is <= k/100
  (the paper's Fig. 4);
* recall at k% over successful trials = fraction of all trials that reached the goal *and*
  have collision ratio <= k/100 (the paper's Fig. 5).

Each reads an episode's ``success`` and ``collision_ratio`` as logged: a diverged episode is
no success, and one whose state became non-finite has a collision ratio above 0
(:mod:`rmpc_jax.loop.log`).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

RECALL_KS = (0, 5, 10, 20, 30, 50)


def recall_at(ratios: Sequence[float], ks: Iterable[float] = RECALL_KS,
              success: Sequence[bool] | None = None) -> dict[str, float]:
    """Recall at each k% collision ratio.

    Args:
      ratios: (S,) collision ratios in [0, 1].
      ks: thresholds in percent.
      success: (S,) if given, a trial counts only if it also succeeded.

    Returns:
      ``{"recall@k": value}`` for each k; NaN for an empty set of trials.
    """
    r = np.asarray(ratios, np.float64)
    ok = np.ones_like(r, bool) if success is None else np.asarray(success, bool)
    out = {}
    for k in ks:
        # A small epsilon so that e.g. 1/20 counts as <= 5% despite float round-off.
        hit = (r <= k / 100 + 1e-9) & ok
        out[f"recall@{k:g}"] = float(hit.mean()) if r.size else float("nan")
    return out


def summarize_method(rows: Sequence[dict], ks: Iterable[float] = RECALL_KS) -> dict:
    """Summary of one method's episode rows (dicts as written to ``episodes.jsonl``).

    ``final_distance_mean`` is the mean over the rows with a final distance (a row writes
    ``null`` for one that is not finite); NaN with none.
    """
    ks = tuple(ks)
    ratios = [r["collision_ratio"] for r in rows]
    success = [bool(r["success"]) for r in rows]
    finals = [r["final_distance"] for r in rows if r["final_distance"] is not None]
    out = {
        "trials": len(rows),
        "success_rate": float(np.mean(success)) if rows else float("nan"),
        "collision_ratio_mean": float(np.mean(ratios)) if rows else float("nan"),
        "collision_ratio_median": float(np.median(ratios)) if rows else float("nan"),
        "final_distance_mean": float(np.mean(finals)) if finals else float("nan"),
        "nan_count": int(sum(r["nan_count"] for r in rows)),
    }
    out.update({f"all_{k}": v for k, v in recall_at(ratios, ks).items()})
    out.update({f"success_{k}": v for k, v in recall_at(ratios, ks, success).items()})
    return out
