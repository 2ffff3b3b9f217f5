"""Library code behind the ``experiments/`` commands: the studies, their store and reports.

* :mod:`~rmpc_jax.study.config`: what the simulation study (``experiments.sim_eval``) runs,
  :class:`~rmpc_jax.study.config.EvalConfig`, and its scenes.
* :mod:`~rmpc_jax.study.evaluate`: the study itself, :func:`~rmpc_jax.study.evaluate.run_study`.
* :mod:`~rmpc_jax.study.store`: the resumable ``episodes.jsonl`` / ``config.json`` store.
* :mod:`~rmpc_jax.study.runner`: worker processes that share a study's units.
* :mod:`~rmpc_jax.study.cluster`: a study as Ray tasks over a cluster (``--cluster ray``).
* :mod:`~rmpc_jax.study.report`: summary, table and figures of a study.
* :mod:`~rmpc_jax.study.compare`: paired tests of methods over runs (``experiments.compare``).
* :mod:`~rmpc_jax.study.bench`: throughput timers (``experiments.bench``).
* :mod:`~rmpc_jax.study.field_profile`: the field's cost, piece by piece
  (``experiments.field_profile``).
* :mod:`~rmpc_jax.study.planar`: the planar physics sketch (``experiments.planar_estimate``).
* :mod:`~rmpc_jax.study.recompose`: recomposition scores (``experiments.recompose_eval``).
* :mod:`~rmpc_jax.study.render`: one episode as a GIF (``experiments.render_episode``).

Nothing is imported here, so that ``import rmpc_jax.study.store`` stays light.
"""
