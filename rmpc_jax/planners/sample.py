"""RMPC's single draw (``search="sample"``, the paper's RMPC): K weight vectors, act on the best.

Each control step draws K weight vectors (row 0 is the current mean, so the fixed-weight
RMP policy is always a candidate), rolls all of them out in one batched look-ahead
(:mod:`rmpc_jax.planners.rmpc_base`), and executes the first action of the rollout with the
best discounted return. With ``keep_best=True`` the winning weights become the mean around
which the next step's samples are drawn (log-space perturbation), otherwise every step
samples around the defaults, as in the paper.

Ties (``tie_break``): while no rollout moves anything, every return is 0 and ``argmax``
takes row 0 whatever the samples did; for the car that can leave it standing half lined up
beside the target (docs/rccar.md, "Stalls at the hand-over"). With ``tie_break`` the
samples whose return is within :data:`rmpc_jax.planners.search.TIE_TOLERANCE` of the best
are ranked by how near their last look-ahead state is to the pre-push pose of the straight
push (``-rmp.approach_distance``: a Reeds–Shepp length for a robot that turns): a
lexicographic choice, so unlike shaping it never trades the target's progress or an
obstacle's motion for the approach. Off by default; docs/rccar.md ("Stalls at the
hand-over") has what it measured.

Hold (``hold = h >= 0``, None: off): the last step's winning weights are drawn again as
row 1, and they win again unless another sample's return beats theirs by more than ``h``
(m of discounted return). The field then follows one set of weights while no sample is
clearly better, instead of switching to whichever of K near-equal draws came out on top,
which for the car flips the steering between full locks from step to step
(docs/results/push_plan_dev/README.md, the trace). A step whose returns are all tied
(:func:`rmpc_jax.planners.search.all_tied`: nothing moves within H, as in an approach)
chooses as without hold, and what it chose is held next; an escape's changes to the
weights are not held. Row 0 stays the mean.

Escape (``escape_after = N > 0``, a robot with the pose approach): after N control steps
with the target still and the robot near it, M steps in which every sample has the push off
and the staging pinned, so that the car comes in again lined up
(:mod:`rmpc_jax.planners.escape`).

Shapes: K samples, W weights (:data:`rmpc_jax.rmp.WEIGHT_NAMES`).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from rmpc_jax import rmp
from rmpc_jax.planners.base import Planner, SceneParams, Spec
from rmpc_jax.planners.escape import escape_weights, stall_count
from rmpc_jax.planners.rmpc_base import RmpcConfig, imagination, variant_key
from rmpc_jax.planners.search import all_tied, choose, sample_around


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
      held: (W,) the last step's winning weights (``hold``; the mean before the first step).
    """

    key: jax.Array
    params: SceneParams
    mean: jax.Array
    nan_count: jax.Array
    last_best: jax.Array
    anchor: jax.Array
    still: jax.Array
    tied_count: jax.Array
    held: jax.Array


def make(spec: Spec, params0: SceneParams, cfg: RmpcConfig, mj_model=None) -> Planner:
    """The single-draw RMPC planner of ``cfg`` (``search="sample"``).

    ``mj_model`` and the errors: :func:`rmpc_jax.planners.rmpc_base.imagination`.
    """
    imagine = imagination(spec, params0, cfg, mj_model, "sample")
    escape_after, ranges = cfg.escape_after, cfg.ranges
    window = (escape_after, cfg.escape_steps) if escape_after else (0, 0)
    hold = None if cfg.hold is None else jnp.float32(cfg.hold)

    def init(key, params: SceneParams | None = None) -> RmpcState:
        params = params0 if params is None else params
        anchor = jnp.full(2, jnp.inf, jnp.float32)  # the first observation sets it
        w0 = rmp.default_weights()
        return RmpcState(key, params, w0, jnp.int32(0), jnp.int32(0), anchor, jnp.int32(0),
                         jnp.int32(0), w0)  # fmt: skip

    def step(state: RmpcState, obs):
        key, sub = jax.random.split(state.key)
        weights = sample_around(sub, state.mean, cfg.samples, ranges)  # (K, W)
        if hold is not None:
            weights = weights.at[1].set(state.held)
        drawn = weights  # before an escape's changes: what hold and keep_best keep
        anchor, still = stall_count(spec, obs, state.anchor, state.still, window)
        if escape_after > 0:
            weights = escape_weights(weights, still >= escape_after, cfg.escape_stage)
        p = state.params
        ret, first, bad, value = imagine(p, obs, weights, variant_key(sub))
        best = choose(ret, value) if cfg.tie_break else jnp.argmax(ret)
        tied_now = all_tied(ret)
        if hold is not None:
            kept = jnp.isfinite(ret[1]) & (ret[1] >= ret[best] - hold) & ~tied_now
            best = jnp.where(kept, 1, best)
        action = spec.robot.clip_action(spec.robot_params, first[best])
        mean = drawn[best] if cfg.keep_best else state.mean
        nan = state.nan_count + jnp.sum(bad).astype(jnp.int32)
        tied = state.tied_count + tied_now.astype(jnp.int32)
        held = drawn[best] if hold is not None else state.held
        return action, RmpcState(key, p, mean, nan, best.astype(jnp.int32), anchor, still, tied, held)

    return Planner(init, step, spec)
