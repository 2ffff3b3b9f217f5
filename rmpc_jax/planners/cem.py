"""RMPC's cross-entropy search (``search="cem"``) over the flat weight vector.

A warm-started cross-entropy search in the unit space of
:func:`rmpc_jax.planners.search.to_unit` (log-uniform weights in log space, each range
mapped to [0, 1]). A step runs ``iterations`` look-aheads of K samples from the same state
(:mod:`rmpc_jax.planners.rmpc_base`). Each samples K weight vectors from a diagonal Gaussian
(mean, std), clipped to the unit box; row 0 is the best vector seen so far (at the first
iteration, the previous step's winner) and row 1 the default weights. The ``elites`` best
by return refit the mean and std (std floored at ``std_min``). The executed action is the
first action of the best rollout over all iterations. The next step starts from the
refitted mean with the std reset to ``std_init``, and from the winner. Iterations whose
finite returns are all equal (nothing pushed, no shaping) carry no ranking and leave the
distribution unchanged. The cost per step is ``iterations`` look-aheads of K.

Shapes: K samples, W weights (:data:`rmpc_jax.rmp.WEIGHT_NAMES`), E elites.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from rmpc_jax import rmp
from rmpc_jax.planners.base import Planner, SceneParams, Spec
from rmpc_jax.planners.rmpc_base import RmpcConfig, imagination, variant_key
from rmpc_jax.planners.search import from_unit, to_unit


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class CemState:
    """Planner state of ``search="cem"`` (module docstring).

    Attributes:
      key: PRNG key.
      params: the scene's traced inputs.
      mean: (W,) mean of the search distribution in unit space (:func:`to_unit`).
      std: (W,) its std in unit space after the last refit.
      best: (W,) the winning weights of the last step.
      best_return: () their return at the last step.
      nan_count: () look-ahead rollouts that went non-finite so far.
      last_best: () iteration (0-based) that found the last step's winner.
    """

    key: jax.Array
    params: SceneParams
    mean: jax.Array
    std: jax.Array
    best: jax.Array
    best_return: jax.Array
    nan_count: jax.Array
    last_best: jax.Array


def make(spec: Spec, params0: SceneParams, cfg: RmpcConfig, mj_model=None) -> Planner:
    """The cross-entropy RMPC planner of ``cfg`` (``search="cem"``).

    ``mj_model`` and the errors: :func:`rmpc_jax.planners.rmpc_base.imagination`.
    """
    imagine = imagination(spec, params0, cfg, mj_model, "cem")
    samples, ranges, n_elites = cfg.samples, cfg.ranges, cfg.elites
    std_init, std_min = cfg.std_init, cfg.std_min
    default = rmp.default_weights()
    unit_default = to_unit(default, ranges)

    def init(key, params: SceneParams | None = None) -> CemState:
        params = params0 if params is None else params
        std = jnp.full_like(unit_default, std_init)
        return CemState(key, params, unit_default, std, default, jnp.float32(0.0), jnp.int32(0),
                        jnp.int32(0))  # fmt: skip

    def step(state: CemState, obs):
        key, sub = jax.random.split(state.key)
        p = state.params
        vkey = variant_key(sub)  # one set of variants for every iteration of the step

        def iteration(i, carry):
            mean, std, best, best_ret, best_act, best_it, nan = carry
            eps = rmp.weight_noise(jax.random.fold_in(sub, i), samples, normal=True)  # (K, W)
            z = mean[None, :] + std[None, :] * eps  # (K, W)
            weights = from_unit(z, ranges).at[0].set(best).at[1].set(default)  # (K, W)
            ret, first, bad, _ = imagine(p, obs, weights, vkey)  # (K,), (K, 4), (K,)
            k = jnp.argmax(ret)
            better = (i == 0) | (ret[k] > best_ret)
            top = jax.lax.top_k(ret, n_elites)[1]  # (E,)
            elite = to_unit(weights[top], ranges)  # (E, W)
            # Tied returns (all finite ones equal) rank nothing: keep the distribution.
            informative = ret[k] > jnp.min(jnp.where(jnp.isfinite(ret), ret, ret[k]))
            new_mean = jnp.where(informative, jnp.mean(elite, axis=0), mean)
            new_std = jnp.where(informative, jnp.maximum(jnp.std(elite, axis=0), std_min), std)
            return (
                new_mean, new_std,
                jnp.where(better, weights[k], best), jnp.where(better, ret[k], best_ret),
                jnp.where(better, first[k], best_act), jnp.where(better, i, best_it),
                nan + jnp.sum(bad).astype(jnp.int32),
            )  # fmt: skip

        std0 = jnp.full_like(state.std, std_init)
        carry = (state.mean, std0, state.best, jnp.float32(-jnp.inf), jnp.zeros(4, jnp.float32),
                 jnp.int32(0), state.nan_count)  # fmt: skip
        mean, std, best, best_ret, act, it, nan = jax.lax.fori_loop(0, cfg.iterations, iteration,
                                                                    carry)  # fmt: skip
        action = spec.robot.clip_action(spec.robot_params, act)
        return action, CemState(key, p, mean, std, best, best_ret, nan, it)

    return Planner(init, step, spec)
