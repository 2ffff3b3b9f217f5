"""Sampling MPC and its open-loop variant, scored in the same MJX look-ahead as RMPC.

**MPC** samples K sequences of the robot's native commands (velocity for the pusher) as
smooth noise around the previous plan (noise on a few knots, linearly interpolated over
H), rolls them out, and executes the first action of the cheapest. The cost is the
target-to-goal distance, plus a term that brings the robot to the pre-push point behind
the target, plus an exponential penalty on the robot's and the target's clearance to the
obstacles, discounted by ``gamma``::

    c = sum_t gamma^t [ d_t + w_approach * a_t + w_obstacle * sum_i exp(-clear_ti / sigma) ]

**open_loop** runs that optimisation once, from the initial state, over the whole
episode (``steps`` control steps, several refinement rounds), then replays the planned
actions without feedback.

Both take ``backend="mjx" | "c"`` and ``mj_model`` for the look-ahead's physics, as RMPC
does (:func:`rmpc_jax.physics.backend.physics_backend`).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from rmpc_jax.physics.backend import physics_backend
from rmpc_jax.physics.mjx import physics_step
from rmpc_jax.physics.rollout import (
    DEFAULT_GAMMA,
    LookaheadConfig,
    PhysicsStep,
    Trajectory,
    lookahead,
)
from rmpc_jax.planners.base import (
    Planner,
    SceneParams,
    Spec,
    check_positive,
    controller,
    lookahead_model,
    start_data,
    task,
)
from rmpc_jax.scene.arrays import SceneArrays

CLEARANCE_SIGMA = 0.03  # m, decay length of the obstacle penalty


@dataclasses.dataclass(frozen=True)
class MpcConfig:
    """Static MPC settings.

    Attributes:
      samples: K command sequences per step.
      horizon: H control steps.
      knots: noise knots per sequence (smoothness).
      noise: noise standard deviation as a fraction of the command scale.
      gamma: discount of the cost.
      w_approach: weight of the robot-to-pre-push-point distance.
      w_obstacle: weight of the obstacle-clearance penalty.
    """

    samples: int = 64
    horizon: int = 20
    knots: int = 4
    noise: float = 0.5
    gamma: float = DEFAULT_GAMMA
    w_approach: float = 0.5
    w_obstacle: float = 0.5


def interp_matrix(horizon: int, knots: int) -> np.ndarray:
    """(H, knots) linear interpolation weights from knot values to every step."""
    t = np.linspace(0, knots - 1, horizon)
    i = np.clip(np.floor(t).astype(int), 0, knots - 2) if knots > 1 else np.zeros(horizon, int)
    frac = t - i
    m = np.zeros((horizon, knots), np.float32)
    m[np.arange(horizon), i] += 1 - frac if knots > 1 else 1.0
    if knots > 1:
        m[np.arange(horizon), i + 1] += frac
    return m


def mpc_cost(traj: Trajectory, arrays: SceneArrays, cfg: MpcConfig) -> jax.Array:
    """Discounted cost (K,) of look-ahead trajectories (K, H, ...)."""
    target = traj.objects[:, :, 0, :2]  # (K, H, 2)
    obst = traj.objects[:, :, 1:, :2]  # (K, H, M, 2)
    robot = traj.robot[:, :, :2]  # (K, H, 2)
    goal = arrays.goal[None, None, :]
    d = jnp.linalg.norm(target - goal, axis=-1)  # (K, H)
    u = (goal - target) / jnp.maximum(d[..., None], 1e-6)
    pre = target - u * (arrays.radii[0] + arrays.robot_radius)
    app = jnp.linalg.norm(robot - pre, axis=-1)
    r_o = arrays.radii[None, None, 1:]  # (1, 1, M)
    clear_r = jnp.linalg.norm(robot[:, :, None, :] - obst, axis=-1) - r_o - arrays.robot_radius
    clear_t = jnp.linalg.norm(target[:, :, None, :] - obst, axis=-1) - r_o - arrays.radii[0]
    pen = jnp.sum(jnp.exp(-clear_r / CLEARANCE_SIGMA) + jnp.exp(-clear_t / CLEARANCE_SIGMA), -1)
    c = d + cfg.w_approach * app + cfg.w_obstacle * pen  # (K, H)
    disc = cfg.gamma ** jnp.arange(c.shape[1], dtype=c.dtype)
    cost = jnp.sum(c * disc[None, :], axis=-1)
    return jnp.where(traj.nan, jnp.inf, cost)


def command_policy(spec: Spec):
    """Policy ``(qpos, qvel, t, seq (H, 2)) -> action`` that tracks command ``seq[t]``."""
    rq = spec.rq()

    def policy(qpos, qvel, t, seq):
        return spec.robot.command_to_action(spec.robot_params, qpos[rq], qvel[rq], seq[t], spec.dt)

    return policy


def _optimise(spec, cfg, params: SceneParams, data, key, plan, horizon,
              physics: PhysicsStep = physics_step):  # fmt: skip
    """One sampling round: returns (best plan (H, 2), its trajectory, nan count)."""
    scale = spec.robot.command_scale(spec.robot_params)  # (2,)
    interp = jnp.asarray(interp_matrix(horizon, cfg.knots))  # (H, knots)
    knots = jax.random.normal(key, (cfg.samples, cfg.knots, 2)) * cfg.noise * scale[None, None, :]
    noise = jnp.einsum("hk,skc->shc", interp, knots)  # (K, H, 2)
    seqs = spec.robot.clip_command(spec.robot_params, plan[None] + noise).at[0].set(plan)
    look = LookaheadConfig(horizon, spec.lookahead_substeps, cfg.gamma, physics=physics)
    traj = lookahead(look, lookahead_model(spec, params), data, command_policy(spec),
                     controller(spec), seqs, task(spec, params.arrays))  # fmt: skip
    best = jnp.argmin(mpc_cost(traj, params.arrays, cfg))
    pick = jax.tree_util.tree_map(lambda x: x[best], traj)
    return seqs[best], pick, jnp.sum(traj.nan).astype(jnp.int32)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class MpcState:
    """MPC state: key, params, the current plan (H, 2) and the NaN count."""

    key: jax.Array
    params: SceneParams
    plan: jax.Array
    nan_count: jax.Array


def make_mpc(spec: Spec, params0: SceneParams, backend: str = "mjx", mj_model=None,
             **config) -> Planner:  # fmt: skip
    """Build the closed-loop sampling MPC planner (config: :class:`MpcConfig` fields)."""
    cfg = MpcConfig(**config)
    check_positive(samples=cfg.samples, horizon=cfg.horizon, knots=cfg.knots)
    physics = physics_backend(backend, mj_model, params0.lookahead_model()[0])

    def init(key, params: SceneParams | None = None) -> MpcState:
        params = params0 if params is None else params
        return MpcState(key, params, jnp.zeros((cfg.horizon, 2), jnp.float32), jnp.int32(0))

    def step(state: MpcState, obs):
        key, sub = jax.random.split(state.key)
        warm = jnp.concatenate([state.plan[1:], state.plan[-1:]], axis=0)  # shift the plan
        p = state.params
        plan, traj, nan = _optimise(spec, cfg, p, start_data(p, obs), sub, warm, cfg.horizon,
                                    physics)  # fmt: skip
        action = spec.robot.clip_action(spec.robot_params, traj.actions[0])
        return action, MpcState(key, p, plan, state.nan_count + nan)

    return Planner(init, step, spec)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class OpenLoopState:
    """Open-loop state: key, params, planned actions (T, 4), step counter, NaN count."""

    key: jax.Array
    params: SceneParams
    actions: jax.Array
    t: jax.Array
    nan_count: jax.Array


def make_open_loop(spec: Spec, params0: SceneParams, steps: int = 60, rounds: int = 3,
                   backend: str = "mjx", mj_model=None, **config) -> Planner:  # fmt: skip
    """Plan once over ``steps`` control steps from the initial state, then replay blindly."""
    cfg = MpcConfig(**config)
    check_positive(samples=cfg.samples, steps=steps, rounds=rounds, knots=cfg.knots)
    physics = physics_backend(backend, mj_model, params0.lookahead_model()[0])
    cfg = dataclasses.replace(cfg, knots=max(cfg.knots, steps // 10))

    def init(key, params: SceneParams | None = None) -> OpenLoopState:
        params = params0 if params is None else params
        plan = jnp.zeros((steps, 2), jnp.float32)
        nan = jnp.int32(0)
        data0 = params.lookahead_model()[1]
        for _ in range(rounds):  # static unrolled refinement rounds
            key, sub = jax.random.split(key)
            plan, traj, n = _optimise(spec, cfg, params, data0, sub, plan, steps, physics)
            nan = nan + n
        return OpenLoopState(key, params, traj.actions, jnp.int32(0), nan)

    def step(state: OpenLoopState, obs):
        i = jnp.minimum(state.t, steps - 1)
        u = jnp.where(state.t < steps, state.actions[i], jnp.zeros(4, jnp.float32))
        return u, dataclasses.replace(state, t=state.t + 1)

    return Planner(init, step, spec, observes=False)
