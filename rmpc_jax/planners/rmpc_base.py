"""What RMPC's searches share: the settings (:class:`RmpcConfig`) and the scored look-ahead.

:func:`imagination` builds ``imagine(params, obs, weights (K, W), key)``, which rolls K
weight vectors out in one batched look-ahead (:func:`rmpc_jax.physics.rollout.lookahead`)
and scores them; :mod:`rmpc_jax.planners.sample` and :mod:`rmpc_jax.planners.cem` search
over the weights with it.

With ``shaping > 0`` the returns get potential-based shaping with
``Phi = -shaping * rmp.approach_distance`` (:mod:`rmpc_jax.physics.rollout`): while no rollout
moves the target the paper's reward is 0 for all K and ``argmax`` takes row 0, the fixed
weights; shaped, the rollout that ends nearest the pre-push pose wins. Off (0) by default.
With ``tie_break`` the look-ahead also returns each sample's approach value
(:mod:`rmpc_jax.planners.sample`).

``backend="c"`` steps the look-ahead's physics in C MuJoCo on a thread pool instead of MJX
(:mod:`rmpc_jax.physics.c`; for CPU hosts); the field, reward and choice stay jitted.

Robust RMPC (``variants = G > 1``): every weight vector is imagined in G versions of the
planning model, the nominal one and G - 1 whose objects' table friction and mass are
scaled by factors drawn uniformly within ``1 +- variation`` (:mod:`rmpc_jax.variants`),
drawn afresh each step and shared by all K samples and all iterations of the step (common
random numbers). A sample's score is the mean of its G returns, or with ``quantile=q``
their q-quantile; it replaces the return in the choice and in CEM's elites. A look-ahead
then runs G K rollouts.

Shapes: K samples, W weights (:data:`rmpc_jax.rmp.WEIGHT_NAMES`), G variants.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from rmpc_jax import variants as model_variants
from rmpc_jax.physics.backend import physics_backend
from rmpc_jax.physics.rollout import DEFAULT_GAMMA, LookaheadConfig, lookahead
from rmpc_jax.planners.base import (
    SceneParams,
    Spec,
    approach_potential,
    check_positive,
    controller,
    is_number,
    lookahead_model,
    rmp_policy,
    start_data,
    task,
)
from rmpc_jax.planners.escape import ESCAPE_STAGE, ESCAPE_STEPS, check_escape
from rmpc_jax.planners.search import DEFAULT_STD, DEFAULT_STD_MIN, check_search

_VARIANT_STREAM = 0x7A41  # fold_in data of the step key's model-variant stream

# (params, obs, weights (K, W), key) -> (scores (K,), first actions (K, 4), non-finite (K,),
# tie values (K,)).
Imagine = Callable[[SceneParams, Any, jax.Array, jax.Array], tuple]


@dataclasses.dataclass(frozen=True)
class RmpcConfig:
    """RMPC's settings, checked when built (:func:`rmpc_jax.planners.rmpc.make` fills them).

    Attributes:
      samples: K weight vectors per look-ahead.
      horizon: H control steps.
      gamma: the look-ahead's discount.
      keep_best: the winning weights become the mean of the next draw (``search="sample"``).
      ranges: (W, 2) the weights' ranges (None: :data:`rmpc_jax.rmp.DEFAULT_RANGES`).
      batch_size: run the K rollouts in sequential batches of that size
        (:class:`rmpc_jax.physics.rollout.LookaheadConfig`; e.g.
        ``rollout.cpu_safe_batch(nv)`` on CPU); None: all at once.
      shaping: (>= 0, unitless) the scale of the shaping potential (module docstring).
      backend: the look-ahead's physics, ``"mjx"``, ``"c"`` or ``"warp"``
        (:func:`rmpc_jax.physics.backend.physics_backend`).
      search: ``"sample"`` (one draw of K per step, the paper's RMPC,
        :mod:`rmpc_jax.planners.sample`) or ``"cem"`` (:mod:`rmpc_jax.planners.cem`).
      iterations: look-aheads per step (``"cem"``; 1 for ``"sample"``).
      elites: E, CEM's elites; None (the default) is ``max(2, K // 8)`` for ``"cem"`` and
        becomes it.
      std_init: CEM's first std of each step, unit space.
      std_min: the floor of CEM's refitted std.
      variants: G model variants (robust RMPC, module docstring; 1: off).
      variation: in [0, 1), the spread of the variants' scales.
      quantile: None (the mean of the G returns) or in (0, 1), the score's quantile.
      disturbance: (>= 0) the weight of the obstacles' motion in the look-ahead's reward
        (:func:`rmpc_jax.physics.rollout.reward`; 1 is the paper's reward).
      tie_break: rank tied returns by the approach distance of the last look-ahead state
        (``"sample"`` only).
      hold: None (off) or h >= 0 (m of discounted return): the last step's winner is drawn
        again and kept unless beaten by more than ``h`` or all returns tie (``"sample"`` only, not with
        ``keep_best``; :mod:`rmpc_jax.planners.sample`).
      escape_after: N >= 0 control steps of a stall before an escape (0: off; a robot with
        the pose approach, ``"sample"`` only; :mod:`rmpc_jax.planners.escape`).
      escape_steps: M >= 1 control steps of an escape.
      escape_stage: m >= 0, the staging distance pinned while escaping.

    Raises:
      ValueError: naming the first invalid field (those that depend on the robot are
        checked by :func:`imagination`).
    """

    samples: int = 64
    horizon: int = 20
    gamma: float = DEFAULT_GAMMA
    keep_best: bool = False
    ranges: Any = None
    batch_size: int | None = None
    shaping: float = 0.0
    backend: str = "mjx"
    search: str = "sample"
    iterations: int = 1
    elites: int | None = None
    std_init: float = DEFAULT_STD
    std_min: float = DEFAULT_STD_MIN
    variants: int = 1
    variation: float = model_variants.DEFAULT_VARIATION
    quantile: float | None = None
    disturbance: float = 1.0
    tie_break: bool = False
    hold: float | None = None
    escape_after: int = 0
    escape_steps: int = ESCAPE_STEPS
    escape_stage: float = ESCAPE_STAGE

    def __post_init__(self):
        check_positive(samples=self.samples, horizon=self.horizon, variants=self.variants)
        if not (is_number(self.variation) and 0.0 <= self.variation < 1.0):
            raise ValueError(f"variation: must be a number in [0, 1), got {self.variation!r}")
        q = self.quantile
        if q is not None and not (is_number(q) and 0.0 < q < 1.0):
            raise ValueError(f"quantile: must be None (the mean) or a number in (0, 1), got {q!r}")
        if self.variants == 1 and q is not None:
            raise ValueError("quantile: scores the returns of variants > 1 model variants")
        s = self.shaping
        if not (isinstance(s, (int, float)) and not isinstance(s, bool) and s >= 0.0):
            raise ValueError(f"shaping: must be a number >= 0, got {s!r}")
        if not (is_number(self.disturbance) and self.disturbance >= 0.0):
            raise ValueError(f"disturbance: must be a number >= 0, got {self.disturbance!r}")
        if self.batch_size is not None:
            check_positive(batch_size=self.batch_size)
        elites = check_search(self.samples, self.search, self.iterations, self.elites,
                              self.std_init, self.std_min, self.keep_best)  # fmt: skip
        if self.search == "cem":
            object.__setattr__(self, "elites", elites)
        if not isinstance(self.tie_break, (bool, np.bool_)):
            raise ValueError(f"tie_break: must be True or False, got {self.tie_break!r}")
        if self.tie_break and self.search != "sample":
            raise ValueError("tie_break: only for search='sample'")
        h = self.hold
        if h is not None:
            if not (is_number(h) and h >= 0.0):
                raise ValueError(f"hold: must be None (off) or a number >= 0, got {h!r}")
            if self.search != "sample" or self.keep_best:
                raise ValueError("hold: only for search='sample' without keep_best")
            if self.samples < 2:
                raise ValueError(f"hold: needs samples >= 2 (row 1 is the held weights), got {self.samples}")


def variant_key(sub: jax.Array) -> jax.Array:
    """The key of a step's model variants, from the step's key ``sub``."""
    return jax.random.fold_in(sub, _VARIANT_STREAM)


def imagination(spec: Spec, params0: SceneParams, cfg: RmpcConfig, mj_model=None,
                search: str | None = None) -> Imagine:  # fmt: skip
    """RMPC's scored look-ahead :data:`Imagine` for a template.

    Args:
      spec: the template's static spec.
      params0: a scene of the template (the C and Warp engines check their model with it).
      cfg: the settings.
      mj_model: for ``backend="c"`` or ``"warp"``, the look-ahead's C model.
      search: the search that asks (``cfg.search`` must be it); None: any.

    Raises:
      ValueError: naming the first invalid field (``search``, the escape's settings against
        the robot, the backend, the discount).
    """
    if search is not None and cfg.search != search:
        raise ValueError(f"search: {cfg.search!r}, but this is the {search!r} search's planner")
    check_escape(spec, cfg.search, cfg.escape_after, cfg.escape_steps, cfg.escape_stage)
    physics = physics_backend(cfg.backend, mj_model, params0.lookahead_model()[0])
    config = LookaheadConfig(cfg.horizon, spec.lookahead_substeps, cfg.gamma, cfg.batch_size,
                             float(cfg.disturbance), physics)  # fmt: skip
    ctrl = controller(spec)
    object_dofs = spec.oq()
    samples, variants = cfg.samples, cfg.variants

    def imagine(p: SceneParams, obs, weights, key):
        """Scores (K,), first actions (K, 4), non-finite flags (K,) and tie values (K,)."""
        phi = approach_potential(spec, p.arrays, cfg.shaping) if cfg.shaping > 0 else None
        value = approach_potential(spec, p.arrays, 1.0) if cfg.tie_break else None
        model = lookahead_model(spec, p)
        fields = None
        if variants > 1:
            scales = model_variants.variant_scales(key, variants, spec.num_objects, cfg.variation)
            fields = model_variants.vary_objects(model, object_dofs, scales)  # (G, ...)
            fields = {k: jnp.repeat(v, samples, axis=0) for k, v in fields.items()}  # (G K, ...)
            weights = jnp.tile(weights, (variants, 1))  # (G K, W)
        traj = lookahead(
            config, model, start_data(p, obs), rmp_policy(spec, p.arrays), ctrl, weights,
            task(spec, p.arrays), model_fields=fields, potential=phi, terminal=value,
        )  # fmt: skip
        if variants == 1:
            return traj.returns, traj.first_action, traj.nan, traj.terminal
        score = model_variants.robust_score(traj.returns.reshape(variants, samples), cfg.quantile)
        nan = jnp.any(traj.nan.reshape(variants, samples), axis=0)
        tie = jnp.mean(traj.terminal.reshape(variants, samples), axis=0)
        return score, traj.first_action[:samples], nan, tie  # the first action is the state's

    return imagine
