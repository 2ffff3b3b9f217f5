"""RMPC: sample K RMPflow weight vectors, imagine each for H steps in MJX, act on the best.

Each control step draws K weight vectors (row 0 is the current mean, so the fixed-weight
RMP policy is always a candidate), rolls all of them out in one batched look-ahead,
and executes the first action of the rollout with the best discounted return. With
``keep_best=True`` the winning weights become the mean around which the next step's
samples are drawn (log-space perturbation), otherwise every step samples around the
defaults, as in the paper.

``search="cem"`` replaces the single draw by a warm-started cross-entropy search over the
flat weight vector, in the unit space of :func:`rmpc_jax.planners.search.to_unit` (log-uniform weights in log
space, each range mapped to [0, 1]). A step runs ``iterations`` look-aheads of K samples
from the same state. Each samples K weight vectors from a diagonal Gaussian (mean,
std), clipped to the unit box; row 0 is the best vector seen so far (at the first
iteration, the previous step's winner) and row 1 the default weights. The ``elites`` best
by return refit the mean and std (std floored at ``std_min``). The executed action is the
first action of the best rollout over all iterations. The next step starts from the
refitted mean with the std reset to ``std_init``, and from the winner. Iterations whose
finite returns are all equal (nothing pushed, no shaping) carry no ranking and leave the
distribution unchanged. The cost per step is ``iterations`` look-aheads of K.

With ``shaping > 0`` the returns get potential-based shaping with
``Phi = -shaping * rmp.approach_distance`` (:mod:`rmpc_jax.physics.rollout`): while no rollout moves
the target the paper's reward is 0 for all K and ``argmax`` takes row 0, the fixed weights;
shaped, the rollout that ends nearest the pre-push pose wins. Off (0) by default.

Ties (``tie_break``): while no rollout moves anything, every return is 0 and ``argmax``
takes row 0 whatever the samples did; for the car that can leave it standing half lined up
beside the target (docs/rccar.md, "Stalls at the hand-over"). With ``tie_break`` the
samples whose return is within :data:`rmpc_jax.planners.search.TIE_TOLERANCE` of the best are ranked by how near
their last look-ahead state is to the pre-push pose of the straight push
(``-rmp.approach_distance``: a Reeds–Shepp length for a robot that turns): a lexicographic
choice, so unlike shaping it never trades the target's progress or an obstacle's motion
for the approach. Off by default: on the car's 24 development scenes it solved 14 against
16 without it (docs/rccar.md, "Stalls at the hand-over").

Escape (``escape_after = N > 0``, a robot with the pose approach, ``search="sample"``):
after N control steps with the target still and the robot near it, M steps in which every
sample has the push off and the staging pinned, so that the car comes in again lined up
(:mod:`rmpc_jax.planners.escape`).

``backend="c"`` steps the look-ahead's physics in C MuJoCo on a thread pool instead of MJX
(:mod:`rmpc_jax.physics.c`; for CPU hosts); the field, reward and choice stay jitted.

Robust RMPC (``variants = G > 1``): every weight vector is imagined in G versions of the
planning model, the nominal one and G - 1 whose objects' table friction and mass are
scaled by factors drawn uniformly within ``1 +- variation`` (:mod:`rmpc_jax.variants`),
drawn afresh each step and shared by all K samples and all iterations of the step (common
random numbers). A sample's score is the mean of its G returns, or with ``quantile=q``
their q-quantile; it replaces the return in the choice and in CEM's elites. A look-ahead
then runs G K rollouts.

Shapes: K samples, W weights (:data:`rmpc_jax.rmp.WEIGHT_NAMES`), E elites, G variants.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from rmpc_jax import rmp
from rmpc_jax import variants as model_variants
from rmpc_jax.physics.backend import physics_backend
from rmpc_jax.physics.rollout import DEFAULT_GAMMA, LookaheadConfig, lookahead
from rmpc_jax.planners.base import (
    Planner,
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
from rmpc_jax.planners.escape import (
    ESCAPE_STAGE,
    ESCAPE_STEPS,
    check_escape,
    escape_weights,
    stall_count,
)
from rmpc_jax.planners.search import (
    DEFAULT_STD,
    DEFAULT_STD_MIN,
    all_tied,
    check_search,
    choose,
    from_unit,
    sample_around,
    to_unit,
)

_VARIANT_STREAM = 0x7A41  # fold_in data of the step key's model-variant stream


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class RmpcState:
    """Planner state.

    Attributes:
      key: PRNG key.
      params: the scene's traced inputs.
      mean: (W,) weights around which samples are drawn.
      nan_count: () look-ahead rollouts that went non-finite so far.
      last_best: () index of the winning sample at the last step.
      anchor: (2,) where the target was when it last moved (escape).
      still: () control steps since then with the robot near the target (escape).
      tied_count: () control steps so far whose K returns were all tied
        (:func:`rmpc_jax.planners.search.all_tied`): steps at which the look-ahead ranked nothing.
    """

    key: jax.Array
    params: SceneParams
    mean: jax.Array
    nan_count: jax.Array
    last_best: jax.Array
    anchor: jax.Array
    still: jax.Array
    tied_count: jax.Array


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


def check_robust(variants: int, variation: float, quantile: float | None) -> None:
    """Check robust RMPC's settings of :func:`make`.

    Raises:
      ValueError: naming the first invalid field.
    """
    if not (is_number(variation) and 0.0 <= variation < 1.0):
        raise ValueError(f"variation: must be a number in [0, 1), got {variation!r}")
    if quantile is not None and not (is_number(quantile) and 0.0 < quantile < 1.0):
        raise ValueError(f"quantile: must be None (the mean) or a number in (0, 1), got {quantile!r}")
    if variants == 1 and quantile is not None:
        raise ValueError("quantile: scores the returns of variants > 1 model variants")


def make(spec: Spec, params0: SceneParams, samples: int = 64, horizon: int = 20,
         gamma: float = DEFAULT_GAMMA, keep_best: bool = False, ranges=None,
         batch_size: int | None = None, shaping: float = 0.0, backend: str = "mjx",
         mj_model=None, search: str = "sample", iterations: int = 1, elites: int | None = None,
         std_init: float = DEFAULT_STD, std_min: float = DEFAULT_STD_MIN, variants: int = 1,
         variation: float = model_variants.DEFAULT_VARIATION,
         quantile: float | None = None, disturbance: float = 1.0,
         tie_break: bool = False, escape_after: int = 0, escape_steps: int = ESCAPE_STEPS,
         escape_stage: float = ESCAPE_STAGE) -> Planner:  # fmt: skip
    """Build the RMPC planner (see the module docstring).

    ``batch_size`` runs the K look-ahead rollouts in sequential batches of that size
    (:class:`rmpc_jax.physics.rollout.LookaheadConfig`; e.g. ``rollout.cpu_safe_batch(nv)`` on CPU).
    ``shaping`` (>= 0, unitless) scales the shaping potential (module docstring).
    ``backend`` is the look-ahead's physics, ``"mjx"`` or ``"c"``; ``"c"`` needs
    ``mj_model``, the C model of the look-ahead (:func:`rmpc_jax.physics.backend.physics_backend`).

    ``search`` is ``"sample"`` (one draw of K per step, the paper's RMPC) or ``"cem"``
    (module docstring), whose settings are ``iterations`` (look-aheads per step),
    ``elites`` (E, default ``max(2, K // 8)``), ``std_init`` (each step's first std, unit
    space) and ``std_min`` (the floor of a refitted std).

    ``variants`` (G), ``variation`` (in [0, 1)) and ``quantile`` (None: the mean; else in
    (0, 1)) make it robust RMPC (module docstring).

    ``disturbance`` (>= 0) weighs the obstacles' motion in the look-ahead's reward
    (:func:`rmpc_jax.physics.rollout.reward`; 1 is the paper's reward).

    ``tie_break`` ranks tied returns by the approach distance of the last look-ahead state
    (module docstring; ``search="sample"`` only).

    ``escape_after`` (N >= 0 control steps; 0: off), ``escape_steps`` (M >= 1 control steps)
    and ``escape_stage`` (m, >= 0) are the escape from a stall at the hand-over (module docstring; a robot with the pose approach,
    ``search="sample"`` only).
    """
    check_positive(samples=samples, horizon=horizon, variants=variants)
    check_robust(variants, variation, quantile)
    if not (isinstance(shaping, (int, float)) and not isinstance(shaping, bool) and shaping >= 0.0):
        raise ValueError(f"shaping: must be a number >= 0, got {shaping!r}")
    if not (is_number(disturbance) and disturbance >= 0.0):
        raise ValueError(f"disturbance: must be a number >= 0, got {disturbance!r}")
    if batch_size is not None:
        check_positive(batch_size=batch_size)
    n_elites = check_search(samples, search, iterations, elites, std_init, std_min, keep_best)
    if not isinstance(tie_break, (bool, np.bool_)):
        raise ValueError(f"tie_break: must be True or False, got {tie_break!r}")
    if tie_break and search != "sample":
        raise ValueError("tie_break: only for search='sample'")
    check_escape(spec, search, escape_after, escape_steps, escape_stage)
    window = (escape_after, escape_steps) if escape_after else (0, 0)
    physics = physics_backend(backend, mj_model, params0.lookahead_model()[0])
    config = LookaheadConfig(horizon, spec.lookahead_substeps, gamma, batch_size,
                             float(disturbance), physics)  # fmt: skip
    ctrl = controller(spec)

    object_dofs = spec.oq()

    def imagine(p: SceneParams, obs, weights, key):
        """Scores (K,), first actions (K, 4), non-finite flags (K,) and tie values (K,)."""
        phi = approach_potential(spec, p.arrays, shaping) if shaping > 0 else None
        value = approach_potential(spec, p.arrays, 1.0) if tie_break else None
        model = lookahead_model(spec, p)
        fields = None
        if variants > 1:
            scales = model_variants.variant_scales(key, variants, spec.num_objects, variation)
            fields = model_variants.vary_objects(model, object_dofs, scales)  # (G, ...)
            fields = {k: jnp.repeat(v, samples, axis=0) for k, v in fields.items()}  # (G K, ...)
            weights = jnp.tile(weights, (variants, 1))  # (G K, W)
        traj = lookahead(
            config, model, start_data(p, obs), rmp_policy(spec, p.arrays), ctrl, weights,
            task(spec, p.arrays), model_fields=fields, potential=phi, terminal=value,
        )  # fmt: skip
        if variants == 1:
            return traj.returns, traj.first_action, traj.nan, traj.terminal
        score = model_variants.robust_score(traj.returns.reshape(variants, samples), quantile)
        nan = jnp.any(traj.nan.reshape(variants, samples), axis=0)
        tie = jnp.mean(traj.terminal.reshape(variants, samples), axis=0)
        return score, traj.first_action[:samples], nan, tie  # the first action is the state's

    def variant_key(sub):
        return jax.random.fold_in(sub, _VARIANT_STREAM)

    def init(key, params: SceneParams | None = None) -> RmpcState:
        params = params0 if params is None else params
        anchor = jnp.full(2, jnp.inf, jnp.float32)  # the first observation sets it
        return RmpcState(key, params, rmp.default_weights(), jnp.int32(0), jnp.int32(0),
                         anchor, jnp.int32(0), jnp.int32(0))  # fmt: skip

    def step(state: RmpcState, obs):
        key, sub = jax.random.split(state.key)
        weights = sample_around(sub, state.mean, samples, ranges)  # (K, W)
        anchor, still = stall_count(spec, obs, state.anchor, state.still, window)
        if escape_after > 0:
            weights = escape_weights(weights, still >= escape_after, escape_stage)
        p = state.params
        ret, first, bad, value = imagine(p, obs, weights, variant_key(sub))
        best = choose(ret, value) if tie_break else jnp.argmax(ret)
        action = spec.robot.clip_action(spec.robot_params, first[best])
        mean = weights[best] if keep_best else state.mean
        nan = state.nan_count + jnp.sum(bad).astype(jnp.int32)
        tied = state.tied_count + all_tied(ret).astype(jnp.int32)
        return action, RmpcState(key, p, mean, nan, best.astype(jnp.int32), anchor, still, tied)

    if search == "sample":
        return Planner(init, step, spec)

    default = rmp.default_weights()
    unit_default = to_unit(default, ranges)

    def cem_init(key, params: SceneParams | None = None) -> CemState:
        params = params0 if params is None else params
        std = jnp.full_like(unit_default, std_init)
        return CemState(key, params, unit_default, std, default, jnp.float32(0.0), jnp.int32(0),
                        jnp.int32(0))  # fmt: skip

    def cem_step(state: CemState, obs):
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
        mean, std, best, best_ret, act, it, nan = jax.lax.fori_loop(0, iterations, iteration, carry)
        action = spec.robot.clip_action(spec.robot_params, act)
        return action, CemState(key, p, mean, std, best, best_ret, nan, it)

    return Planner(cem_init, cem_step, spec)
