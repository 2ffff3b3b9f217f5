"""Running and storing studies: the code behind ``python -m experiments.sim_eval``.

* :mod:`~rmpc_jax.study.config`: what the simulation study runs,
  :class:`~rmpc_jax.study.config.EvalConfig`; :mod:`~rmpc_jax.study.scenes`: its scenes;
  :mod:`~rmpc_jax.study.methods`: each method's planner settings;
  :mod:`~rmpc_jax.study.budget`: the episode budget of a scene.
* :mod:`~rmpc_jax.study.evaluate`: the study itself, :func:`~rmpc_jax.study.evaluate.run_study`;
  :mod:`~rmpc_jax.study.units`: its units of work (a batch of episodes) and
  :mod:`~rmpc_jax.study.batching`: their batch sizes.
* :mod:`~rmpc_jax.study.runner`: worker processes that share a study's units;
  :mod:`~rmpc_jax.study.cluster`: a study as Ray tasks over a cluster (``--cluster ray``).
* :mod:`~rmpc_jax.study.store`: the resumable ``episodes.jsonl`` / ``config.json`` store;
  :mod:`~rmpc_jax.study.rows`: an episode's row; :mod:`~rmpc_jax.study.provenance`: the code
  and host that made it.
* :mod:`~rmpc_jax.study.report`: the summary, table and figures a run writes when it ends.

Comparing runs is :mod:`rmpc_jax.analysis`; throughput and profiles are :mod:`rmpc_jax.bench`.
Nothing is imported here, so that ``import rmpc_jax.study.store`` stays light.
"""
