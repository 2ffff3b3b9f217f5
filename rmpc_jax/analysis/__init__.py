"""Reading finished studies and episodes: paired comparisons, their statistics, and renders.

* :mod:`~rmpc_jax.analysis.compare`: paired comparison of methods over one or more study runs
  (``experiments.compare``).
* :mod:`~rmpc_jax.analysis.stats`: McNemar's exact test and Wilcoxon's signed-rank test.
* :mod:`~rmpc_jax.analysis.render`: one episode and its look-ahead as a GIF
  (``experiments.render_episode``).

Nothing is imported here.
"""
