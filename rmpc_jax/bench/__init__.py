"""Timing and profiling the look-ahead, the planner and their physics.

* :mod:`~rmpc_jax.bench.throughput`: throughput timers of the look-ahead, the planner step,
  C MuJoCo and the NumPy reference (``experiments.bench``).
* :mod:`~rmpc_jax.bench.field_profile`: the field's cost, piece by piece
  (``experiments.field_profile``).
* :mod:`~rmpc_jax.bench.planar`: the planar physics sketch (``experiments.planar_estimate``).

Nothing is imported here.
"""
