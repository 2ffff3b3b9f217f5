"""Fit the factor of ``--steps auto`` to a development run at a long T, and check it.

Usage (from the repository root): python docs/results/budget_dev/fit.py RUN_DIR [COVERAGE]
RUN_DIR is a sim_eval run (episodes.jsonl, scenes.json). For every method and for all
methods pooled it prints the least factor (rmpc_jax.study.budget.fit_factor) that keeps
COVERAGE (default 1) of the successes with the pusher's floor (80), and, for the pooled fit
rounded up to a half, each method's successes within the run's T and within its own
auto budget, and the mean budget. open_loop plans over the whole T, so its episodes at a
shorter budget are not those of the run; it is left out of the fit.
"""

import json
import math
import pathlib
import sys

import numpy as np

from rmpc_jax.robots import Pusher
from rmpc_jax.scene import Scene
from rmpc_jax.study import budget

FLOOR = Pusher.BUDGET_FLOOR
run = pathlib.Path(sys.argv[1])
coverage = float(sys.argv[2]) if len(sys.argv) > 2 else 1.0
scenes = [Scene.from_dict(d) for d in json.loads((run / "scenes.json").read_text())]
rows = [json.loads(line) for line in (run / "episodes.jsonl").read_text().splitlines() if line]
paths = {i: budget.path_steps(s) for i, s in enumerate(scenes)}
methods = list(dict.fromkeys(r["method"] for r in rows))
T = max(int(r["steps"]) for r in rows)
ok = [r for r in rows if r["success"] and r["method"] != "open_loop"]
print(f"run {run}: {len(scenes)} scenes, T = {T}, path_steps {min(paths.values()):.1f}-"
      f"{max(paths.values()):.1f}, pusher floor {FLOOR}, coverage {coverage:g}")
for m in methods:
    mine = [r for r in ok if r["method"] == m]
    if mine:
        c = budget.fit_factor([r["steps"] for r in mine], [paths[r["scene"]] for r in mine],
                              floor=FLOOR, coverage=coverage)
        print(f"  {m:10s} {len(mine):3d} successes, factor {c:.2f}")
pooled = budget.fit_factor([r["steps"] for r in ok], [paths[r["scene"]] for r in ok], floor=FLOOR,
                           coverage=coverage)
factor = math.ceil(2 * pooled) / 2
print(f"  pooled     {len(ok):3d} successes, factor {pooled:.2f} -> {factor:g}")
auto = {i: budget.auto_steps(s, factor=factor) for i, s in enumerate(scenes)}
print(f"with factor {factor:g}: budgets {min(auto.values())}-{max(auto.values())}, "
      f"mean {np.mean(list(auto.values())):.0f}")
for m in methods:
    mine = [r for r in rows if r["method"] == m]
    at_T = sum(r["success"] for r in mine)
    within = sum(r["success"] and r["steps"] <= auto[r["scene"]] for r in mine)
    print(f"  {m:10s} success at T = {T}: {at_T}/{len(mine)}, within the auto budget: {within}")
