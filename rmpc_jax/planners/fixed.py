"""The RMP baseline: RMPflow with the fixed default weights, no look-ahead."""

from __future__ import annotations

import dataclasses

import jax

from rmpc_jax import rmp
from rmpc_jax.planners.base import Planner, SceneParams, Spec, rmp_policy


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class RmpState:
    """Planner state: the key (unused, kept for a uniform interface), params and weights (W,)."""

    key: jax.Array
    params: SceneParams
    weights: jax.Array


def make(spec: Spec, params0: SceneParams, weights=None) -> Planner:
    """Build the fixed-weight RMP planner; ``weights`` (W,) defaults to ``rmp.default_weights()``."""
    w0 = rmp.default_weights() if weights is None else jax.numpy.asarray(weights)
    if w0.shape != (rmp.NUM_WEIGHTS,):
        raise ValueError(f"weights: shape {w0.shape}; expected ({rmp.NUM_WEIGHTS},)")

    def init(key, params: SceneParams | None = None) -> RmpState:
        return RmpState(key, params0 if params is None else params, w0)

    def step(state: RmpState, obs):
        policy = rmp_policy(spec, state.params.arrays)
        action = policy(obs.qpos, obs.qvel, 0, state.weights)
        return spec.robot.clip_action(spec.robot_params, action), state

    return Planner(init, step, spec)
