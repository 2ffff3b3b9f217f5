"""The success-by-T curves of every method of the car's 500-scene ideal study, pooled.

    python docs/results/rccar500_ideal_compare/success_by_steps.py

Writes ``success_by_steps.json`` and ``.png`` here from the two run folders' episodes
(``rmpc_jax.study.evaluate.write_budget_curves``, as ``sim_eval`` writes them per run).
"""

import pathlib

from rmpc_jax.study.compare import read_rows
from rmpc_jax.study.evaluate import write_budget_curves

HERE = pathlib.Path(__file__).parent
rows = [r for run in ("rccar500_ideal", "rccar500_ideal_base")
        for r in read_rows(HERE.parent / run / "episodes.jsonl.gz")]
write_budget_curves(HERE, rows, max(int(r["budget"]) for r in rows))
