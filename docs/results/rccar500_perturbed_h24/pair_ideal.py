"""RMPC in the perturbed world against RMPC in the ideal world, paired by scene.

    python docs/results/rccar500_perturbed_h24/pair_ideal.py [RUN]

RUN is a run folder (``episodes.jsonl``, or ``episodes.jsonl.gz`` as here; default: this
folder). The ideal rows are ``../rccar500_ideal_h24/``'s. Prints, on the scenes of RUN's
RMPC rows: success with its Wilson 95 % interval; success and successful recall at k = 0,
5, 10 % collision ratio in both worlds with exact McNemar tests on the discordant scenes;
the mean collision ratio (Wilcoxon signed-rank), also on the scenes both solve; successes
within 100, 200, 300 and 450 steps; success by template; time per episode and the world's
flags (tipped objects, resets, divergence). ``experiments.compare`` pools runs of one world
only, hence this script.
"""

import collections
import math
import pathlib
import sys

import numpy as np
from scipy.stats import binomtest, wilcoxon

from rmpc_jax.study.compare import read_rows

HERE = pathlib.Path(__file__).parent


def episodes(folder: pathlib.Path) -> list[dict]:
    """The rows of a run folder's ``episodes.jsonl``, or of its ``episodes.jsonl.gz``."""
    path = folder / "episodes.jsonl"
    return read_rows(path if path.is_file() else folder / "episodes.jsonl.gz")


def wilson(s: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval of s successes in n trials."""
    c = (s + z * z / 2) / (n + z * z)
    h = z * math.sqrt(s * (n - s) / n + z * z / 4) / (n + z * z)
    return c - h, c + h


def main(run: pathlib.Path) -> None:
    """Print the module docstring's tables for ``run``."""
    pert = {r["scene"]: r for r in episodes(run) if r["method"] == "rmpc"}
    ideal = {r["scene"]: r for r in episodes(HERE.parent / "rccar500_ideal_h24") if r["method"] == "rmpc"}
    scenes = sorted(pert)
    n, s = len(scenes), sum(pert[k]["success"] for k in scenes)
    lo, hi = wilson(s, n)
    print(f"perturbed RMPC: {s} of {n} solved, {100 * s / n:.1f} % (Wilson 95 % {100 * lo:.1f}-{100 * hi:.1f} %)")
    tests = [("success", lambda r: r["success"])] + [
        (f"successful recall at k = {k} %", lambda r, k=k: r["success"] and r["collision_ratio"] <= k / 100)
        for k in (0, 5, 10)
    ]
    for name, f in tests:
        a, b = {k: f(pert[k]) for k in scenes}, {k: f(ideal[k]) for k in scenes}
        x = sum(a[k] and not b[k] for k in scenes)
        y = sum(b[k] and not a[k] for k in scenes)
        p = binomtest(x, x + y).pvalue if x + y else 1.0
        print(f"{name}: perturbed {sum(a.values())}, ideal {sum(b.values())}; "
              f"only perturbed {x}, only ideal {y}, exact McNemar p = {p:.2g}")
    cp = np.array([pert[k]["collision_ratio"] for k in scenes])
    ci = np.array([ideal[k]["collision_ratio"] for k in scenes])
    print(f"mean collision ratio: perturbed {100 * cp.mean():.2f} % ({int((cp > 0).sum())} episodes with "
          f"a collision), ideal {100 * ci.mean():.2f} % ({int((ci > 0).sum())}); Wilcoxon p = {wilcoxon(cp, ci).pvalue:.2g}")
    both = [k for k in scenes if pert[k]["success"] and ideal[k]["success"]]
    bp = [pert[k]["collision_ratio"] for k in both]
    bi = [ideal[k]["collision_ratio"] for k in both]
    print(f"on the {len(both)} scenes both solve: perturbed {100 * np.mean(bp):.2f} % "
          f"({sum(c > 0 for c in bp)}), ideal {100 * np.mean(bi):.2f} % ({sum(c > 0 for c in bi)})")
    within = [(t, sum(pert[k]["success"] and pert[k]["steps"] <= t for k in scenes),
               sum(ideal[k]["success"] and ideal[k]["steps"] <= t for k in scenes)) for t in (100, 200, 300, 450)]
    print("successes within 100 / 200 / 300 / 450 steps: perturbed "
          + " / ".join(str(a) for _, a, _ in within) + ", ideal " + " / ".join(str(b) for _, _, b in within))
    per = collections.defaultdict(lambda: [0, 0, 0])
    for k in scenes:
        t = per[pert[k]["template"]]
        t[0] += pert[k]["success"]
        t[1] += 1
        t[2] += ideal[k]["success"]
    print("by template, perturbed solved / scenes (ideal solved): "
          + "; ".join(f"{t} {a}/{b} ({c})" for t, (a, b, c) in sorted(per.items(), key=lambda x: -x[1][1])))
    print(f"time per episode {np.mean([pert[k]['wall_s'] for k in scenes]):.0f} s, "
          f"{np.mean([pert[k]['steps'] for k in scenes]):.0f} steps on average; episodes with a tipped object "
          f"{sum(pert[k]['tipped'] > 0 for k in scenes)}, with a world reset {sum(pert[k]['world_resets'] > 0 for k in scenes)}, "
          f"diverged {sum(bool(pert[k]['diverged']) for k in scenes)}")


if __name__ == "__main__":
    main(pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 else HERE)
