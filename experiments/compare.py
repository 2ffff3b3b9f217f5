"""Paired comparison of a study's methods: ``python -m experiments.compare RUN [RUN ...]``.

Pools the episodes of one or more ``experiments.sim_eval`` run folders over the same world
(for example RMPC from a GPU run and the baselines from a CPU run, each made with
``--methods``) and compares every method with ``--reference`` (default ``rmpc``) on the
scenes that both ran (``rmpc_jax.analysis.compare``). Runs of two worlds are refused with the
key they differ in and the two runs (``rmpc_jax.analysis.compare``, "One world": the budget,
the observation, in the ideal world the table friction, in the perturbed world the seed
and each seed's scene index).

* success, with McNemar's exact test on the discordant scenes;
* the collision ratio, with the Wilcoxon signed-rank test on the per-scene ratios;
* successful recall at k = 0, 5, 10 % collision ratio (paper Fig. 5), each with McNemar's
  test on "succeeded with a collision ratio <= k %";
* the mean collision ratios on the scenes that both solve (the study's goal against ``rmp``);
* whether the reference is ahead of every method: on success and on each successful recall
  by a higher value at McNemar p < ``--alpha``, on the mean collision ratio by a lower
  value, and on the scenes that both solve by a collision ratio at most the method's.

With ``--strata`` the comparison is made within each stratum of the scenes too: "obstacle"
where an obstacle overlaps the target's straight sweep to the goal at the start
(``rmpc_jax.scene.geometry.straight_push_blocked``), else "clear"; ``compare.json`` holds
the mean steps to success on the scenes both solve (``steps_both``, ``steps_both_ref``).

Prints a Markdown table; with ``--out DIR`` also writes ``compare.json``, ``compare.md`` and
the recall figures of the pooled episodes (``recall_collision*.png``). A run folder may hold
``episodes.jsonl`` or its gzipped copy ``episodes.jsonl.gz`` (as under docs/results/).
A run given as ``LABEL=DIR`` names its methods ``method[LABEL]``, so that two runs of one
method can be compared, e.g. ``compare w2=results/a w1=results/b --reference "rmpc[w2]"``.
"""

from __future__ import annotations

import argparse
import pathlib


def build_parser() -> argparse.ArgumentParser:
    """The command line."""
    p = argparse.ArgumentParser(prog="python -m experiments.compare", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("runs", nargs="+", help="sim_eval run folders, each DIR or LABEL=DIR")
    p.add_argument("--reference", default="rmpc", help="the method compared with every other")
    p.add_argument("--alpha", type=float, default=0.01,
                   help="McNemar level for 'ahead on success' (the study's goal: 0.01)")
    p.add_argument("--strata", action="store_true",
                   help="compare within each stratum of the scenes too: 'obstacle' (an obstacle "
                        "overlaps the target's straight sweep to the goal) and 'clear'")
    p.add_argument("--out", type=pathlib.Path, default=None,
                   help="write compare.json, compare.md and the recall figures here")
    return p


def main(argv=None) -> None:
    """Entry point."""
    p = build_parser()
    args = p.parse_args(argv)
    if not 0 < args.alpha < 1:
        p.error(f"--alpha: must be in (0, 1), got {args.alpha}")
    from rmpc_jax.analysis.compare import compare_runs, write_comparison  # imports JAX

    try:
        comparison = compare_runs(args.runs, args.reference, args.alpha, by_stratum=args.strata)
    except ValueError as e:
        p.error(str(e))
    print(comparison.text)
    if args.out is not None:
        write_comparison(args.out, comparison)


if __name__ == "__main__":
    main()
