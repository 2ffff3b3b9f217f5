"""RMPC: sample K RMPflow weight vectors, imagine each for H steps in MJX, act on the best.

:func:`make` is the public entry: it checks the settings into an :class:`RmpcConfig` and
builds the planner of its ``search``, one module per search on one base:

* ``search="sample"`` (:mod:`rmpc_jax.planners.sample`, the paper's RMPC): each control
  step draws K weight vectors around a mean (row 0 the mean itself), rolls them out and
  executes the first action of the best return; ``keep_best``, ``tie_break``, ``hold`` and the
  escape from a stall at the hand-over (``escape_after``) are its settings.
* ``search="cem"`` (:mod:`rmpc_jax.planners.cem`): a warm-started cross-entropy search over
  the flat weight vector, ``iterations`` look-aheads of K per step.
* :mod:`rmpc_jax.planners.rmpc_base`: what both share, the settings and the scored
  look-ahead: reward shaping (``shaping``), the physics engine (``backend``) and robust
  RMPC over model variants (``variants``, ``variation``, ``quantile``).

Shapes: K samples, W weights (:data:`rmpc_jax.rmp.WEIGHT_NAMES`).
"""

from __future__ import annotations

from rmpc_jax.planners import cem, sample
from rmpc_jax.planners.base import Planner, SceneParams, Spec
from rmpc_jax.planners.cem import CemState
from rmpc_jax.planners.rmpc_base import RmpcConfig
from rmpc_jax.planners.sample import RmpcState

__all__ = ["CemState", "RmpcConfig", "RmpcState", "make"]

_SEARCHES = {"sample": sample.make, "cem": cem.make}


def make(spec: Spec, params0: SceneParams, mj_model=None, **config) -> Planner:
    """Build the RMPC planner (see the module docstring).

    Args:
      spec: the template's static spec.
      params0: the scene whose params ``init`` takes by default.
      mj_model: for ``backend="c"`` or ``"warp"``, the look-ahead's C model
        (:func:`rmpc_jax.physics.backend.physics_backend`).
      **config: the fields of :class:`RmpcConfig` (``samples``, ``horizon``, ``search``, ...).

    Raises:
      ValueError: naming the first invalid field.
    """
    cfg = RmpcConfig(**config)
    return _SEARCHES[cfg.search](spec, params0, cfg, mj_model)
