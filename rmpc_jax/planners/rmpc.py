"""RMPC: sample K RMPflow weight vectors, imagine each for H steps in MJX, act on the best.

Each control step draws K weight vectors (row 0 is the current mean, so the fixed-weight
RMP policy is always a candidate), rolls all of them out in one batched look-ahead,
and executes the first action of the rollout with the best discounted return. With
``keep_best=True`` the winning weights become the mean around which the next step's
samples are drawn (log-space perturbation), otherwise every step samples around the
defaults, as in the paper.

With ``shaping > 0`` the returns get potential-based shaping with
``Phi = -shaping * rmp.approach_distance`` (:mod:`rmpc_jax.rollout`): while no rollout moves
the target the paper's reward is 0 for all K and ``argmax`` takes row 0, the fixed weights;
shaped, the rollout that ends nearest the pre-push pose wins. Off (0) by default.

``backend="c"`` steps the look-ahead's physics in C MuJoCo on a thread pool instead of MJX
(:mod:`rmpc_jax.c_lookahead`; for CPU hosts); the field, reward and choice stay jitted.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from rmpc_jax import rmp
from rmpc_jax.c_lookahead import physics_backend
from rmpc_jax.planners.base import (
    Planner,
    SceneParams,
    Spec,
    approach_potential,
    check_positive,
    controller,
    rmp_policy,
    start_data,
    task,
)
from rmpc_jax.rollout import DEFAULT_GAMMA, lookahead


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
    """

    key: jax.Array
    params: SceneParams
    mean: jax.Array
    nan_count: jax.Array
    last_best: jax.Array


def sample_around(key, mean, K: int, ranges=None):
    """K weight vectors (K, W): row 0 is ``mean``, rows 1.. random draws re-centred on it.

    A draw ``s`` from :func:`rmp.sample_weights` is moved to ``mean * s / default`` for
    log-uniform entries and ``mean + s - default`` for the others, then clipped to the ranges.
    """
    ranges = jnp.asarray(rmp.DEFAULT_RANGES if ranges is None else ranges, jnp.float32)
    s = rmp.sample_weights(key, K, ranges)  # (K, W)
    d = rmp.default_weights()[None, :]
    m = mean[None, :]
    log = jnp.asarray(rmp.LOG_UNIFORM)[None, :]
    w = jnp.where(log, m * s / d, m + s - d)
    w = jnp.clip(w, ranges[None, :, 0], ranges[None, :, 1])
    return w.at[0].set(mean)


def make(spec: Spec, params0: SceneParams, samples: int = 64, horizon: int = 20,
         gamma: float = DEFAULT_GAMMA, keep_best: bool = False, ranges=None,
         batch_size: int | None = None, shaping: float = 0.0, backend: str = "mjx",
         mj_model=None) -> Planner:  # fmt: skip
    """Build the RMPC planner (see the module docstring).

    ``batch_size`` runs the K look-ahead rollouts in sequential batches of that size
    (:func:`rmpc_jax.rollout.lookahead`; e.g. ``rollout.cpu_safe_batch(nv)`` on CPU).
    ``shaping`` (>= 0, unitless) scales the shaping potential (module docstring).
    ``backend`` is the look-ahead's physics, ``"mjx"`` or ``"c"``; ``"c"`` needs
    ``mj_model``, the C model of the look-ahead (:func:`rmpc_jax.c_lookahead.physics_backend`).
    """
    check_positive(samples=samples, horizon=horizon)
    if not (isinstance(shaping, (int, float)) and not isinstance(shaping, bool) and shaping >= 0.0):
        raise ValueError(f"shaping: must be a number >= 0, got {shaping!r}")
    if batch_size is not None:
        check_positive(batch_size=batch_size)
    physics = physics_backend(backend, mj_model, params0.lookahead_model()[0])
    ctrl = controller(spec)

    def init(key, params: SceneParams | None = None) -> RmpcState:
        params = params0 if params is None else params
        return RmpcState(key, params, rmp.default_weights(), jnp.int32(0), jnp.int32(0))

    def step(state: RmpcState, obs):
        key, sub = jax.random.split(state.key)
        weights = sample_around(sub, state.mean, samples, ranges)  # (K, W)
        p = state.params
        phi = approach_potential(spec, p.arrays, shaping) if shaping > 0 else None
        traj = lookahead(
            p.lookahead_model()[0], start_data(p, obs), rmp_policy(spec, p.arrays), ctrl, weights,
            task(spec, p.arrays), horizon, spec.substeps, gamma, batch_size, phi, physics,
        )  # fmt: skip
        best = jnp.argmax(traj.returns)
        action = spec.robot.clip_action(spec.robot_params, traj.first_action[best])
        mean = weights[best] if keep_best else state.mean
        nan = state.nan_count + jnp.sum(traj.nan).astype(jnp.int32)
        return action, RmpcState(key, p, mean, nan, best.astype(jnp.int32))

    return Planner(init, step, spec)
