"""The batched look-ahead (K futures of H control steps) and the paper's reward.

One look-ahead imagines K futures of horizon H from the same MJX state. Each future is
driven by a *policy* evaluated on the simulated state at every control step (closed loop
inside the imagination): for RMPC the policy is the RMPflow field with one sampled weight
vector, for MPC an open sequence of velocity commands. A control step spans
``substeps`` physics steps, taken by a :data:`PhysicsStep` of one of the engines beside this
module (:mod:`rmpc_jax.physics.backend`): :func:`rmpc_jax.physics.mjx.physics_step` (the
default), :class:`rmpc_jax.physics.c.CPhysics` (C MuJoCo through a host callback) or
:class:`rmpc_jax.physics.warp.WarpPhysics`.

Reward (Section 3 of the paper), per control step t::

    r_t = (d_{t-1} - d_t) - w sum_{i != target} || p_i^t - p_i^{t-1} ||

with ``d`` the target-goal distance, ``p_i = (x_i, y_i, rho_i * yaw_i)`` an obstacle's
planar pose and ``w`` the disturbance weight (``disturbance``; 1 is the paper's reward).
The yaw is weighted by the obstacle's footprint radius ``rho_i``, so a turn is counted as
the arc length its rim travels and is commensurate with a translation. The
return is ``R = sum_j gamma^j r_j`` with ``gamma = 0.95`` by default: over H = 20 steps
the last reward still weighs 0.38, so the score looks across the whole horizon while
preferring progress made early.

Optional potential-based shaping (Ng, Harada & Russell 1999): with a potential ``Phi`` of
the state, each reward gains ``gamma Phi(s_t) - Phi(s_{t-1})``; over the horizon that sums
to ``gamma^H Phi(s_H) - Phi(s_0)`` added to the return (telescoping), which is how it is
computed. It keeps the ranking of behaviours that end in equally good states, and breaks
the ties that the paper's reward leaves while nothing has been pushed yet.

An exploding contact can produce NaN. A rollout with any non-finite state or action gets
return ``-inf`` (it never wins) and is counted in ``Trajectory.nan``.

Shapes: K samples, H horizon, N objects (target first), nq/nv the model's sizes.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from rmpc_jax.constants import DEFAULT_SUBSTEPS
from rmpc_jax.physics.mjx import physics_step

DEFAULT_GAMMA = 0.95


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Trajectory:
    """Outputs of one look-ahead.

    Attributes:
      robot: (K, H, nr) robot joint positions after each control step.
      objects: (K, H, N, 3) object poses ``(x, y, yaw)`` after each control step.
      actions: (K, H, 4) actions ``(vx, vy, ax, ay)`` taken.
      rewards: (K, H) per-step rewards ``r_t``.
      returns: (K,) discounted returns (``-inf`` for rollouts that went non-finite).
      first_action: (K, 4) the action each rollout takes at its first step.
      nan: (K,) whether the rollout went non-finite.
      terminal: (K,) the ``terminal`` value of each rollout's last state (0 without one;
        ``-inf`` for rollouts that went non-finite).
    """

    robot: jax.Array
    objects: jax.Array
    actions: jax.Array
    rewards: jax.Array
    returns: jax.Array
    first_action: jax.Array
    nan: jax.Array
    terminal: jax.Array


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Task:
    """What a rollout is scored on: where the robot and objects sit in qpos, and the goal.

    Build it inside the jitted function (``rmpc_jax.planners.base.task``), so that the qpos
    addresses stay constants of the trace.

    Attributes:
      object_qpos: (N, 3) qpos addresses ``(x, y, yaw)`` of the objects, target first.
      robot_qpos: (nr,) qpos addresses of the robot.
      goal: (2,) goal of the target.
      radii: (N,) footprint radii (yaw weights in the reward).
    """

    object_qpos: Any
    robot_qpos: Any
    goal: jax.Array
    radii: jax.Array


# A policy maps (qpos (nq,), qvel (nv,), t (), policy_params) -> action (4,).
Policy = Callable[[jax.Array, jax.Array, jax.Array, Any], jax.Array]
# A controller maps (qpos, qvel, action) -> ctrl (nu,).
Controller = Callable[[jax.Array, jax.Array, jax.Array], jax.Array]
# A physics step maps (model, data, ctrl (nu,), substeps) -> data one control step later;
# rollouts read only qpos and qvel of the result.
PhysicsStep = Callable[[Any, Any, jax.Array, int], Any]
# A function of the state (qpos (nq,), qvel (nv,)) -> (): a shaping potential or a terminal value.
StateFn = Callable[[jax.Array, jax.Array], jax.Array]


def object_poses(qpos: jax.Array, object_qpos: jax.Array) -> jax.Array:
    """Object poses (N, 3) gathered from qpos (nq,) with the address map (N, 3)."""
    return qpos[object_qpos]


def reward(prev: jax.Array, cur: jax.Array, goal: jax.Array, radii: jax.Array,
           disturbance: float = 1.0) -> jax.Array:
    """The paper's one-step reward.

    Args:
      prev: (N, 3) object poses before the step (target first).
      cur: (N, 3) object poses after the step.
      goal: (2,) goal of the target.
      radii: (N,) footprint radii; they weight yaw in the obstacles' pose distance.
      disturbance: w, the weight of the obstacles' motion (1: the paper's reward).

    Returns:
      () ``(d_prev - d_cur) - w sum_{i>0} ||p_i - p_i_prev||``.
    """
    d_prev = jnp.linalg.norm(prev[0, :2] - goal)
    d_cur = jnp.linalg.norm(cur[0, :2] - goal)
    delta = cur[1:] - prev[1:]
    dyaw = jnp.arctan2(jnp.sin(delta[:, 2]), jnp.cos(delta[:, 2]))
    disp = jnp.stack([delta[:, 0], delta[:, 1], radii[1:] * dyaw], axis=-1)
    # sqrt(x + eps) keeps the gradient finite when an obstacle does not move.
    moved = jnp.sqrt(jnp.sum(disp * disp, axis=-1) + 1e-12) - 1e-6
    return (d_prev - d_cur) - disturbance * jnp.sum(moved)


def discounted_return(rewards: jax.Array, gamma: float) -> jax.Array:
    """``sum_j gamma^j r_j`` over the last axis of ``rewards`` (..., H)."""
    h = rewards.shape[-1]
    return jnp.sum(rewards * gamma ** jnp.arange(h, dtype=rewards.dtype), axis=-1)


@dataclasses.dataclass(frozen=True)
class LookaheadConfig:
    """Static settings of a look-ahead, fixed when a planner is built.

    What changes from call to call (the model and state, the policy and its K parameters,
    the task, per-rollout model fields and the functions that close over a scene's traced
    arrays: ``potential``, ``terminal``) is an argument of :func:`lookahead`; what Python
    branches or loops on, and the engine, is here.

    Attributes:
      horizon: H, control steps.
      substeps: physics steps per control step.
      gamma: discount, in [0, 1].
      batch_size: None, or run the K rollouts as sequential batches of this many
        (``jax.lax.map``) where it is below K; that bounds memory and the batch of MJX's
        dense factorizations. On CPU with jaxlib 0.10 keep ``batch_size * nv**3 / 3`` under
        2e5 (see :func:`cpu_safe_batch`): above that jaxlib's LAPACK kernels split the batch
        onto XLA's intra-op thread pool and wait for it, which deadlocks when as many such
        calls run at once as the pool has threads (seen at K = 256 on 2 cores).
      disturbance: w, the reward's weight of the obstacles' motion (:func:`reward`), >= 0.
      physics: how a control step is taken (:data:`PhysicsStep`);
        :class:`rmpc_jax.physics.c.CPhysics` receives the K samples of a control step in
        one host call.

    Raises:
      ValueError: naming the first invalid field.
    """

    horizon: int
    substeps: int = DEFAULT_SUBSTEPS
    gamma: float = DEFAULT_GAMMA
    batch_size: int | None = None
    disturbance: float = 1.0
    physics: PhysicsStep = physics_step

    def __post_init__(self):
        counts = {"horizon": self.horizon, "substeps": self.substeps, "batch_size": self.batch_size}
        for name, v in counts.items():
            if name == "batch_size" and v is None:
                continue
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < 1:
                raise ValueError(f"{name}: must be a positive integer, got {v!r}")
        if not (_is_number(self.gamma) and 0.0 <= self.gamma <= 1.0):
            raise ValueError(f"gamma: must be a number in [0, 1], got {self.gamma!r}")
        if not (_is_number(self.disturbance) and self.disturbance >= 0.0):
            raise ValueError(f"disturbance: must be a number >= 0, got {self.disturbance!r}")
        if not callable(self.physics):
            raise ValueError(f"physics: must be a PhysicsStep (a callable), got {self.physics!r}")


def _is_number(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def rollout_one(
    config: LookaheadConfig, model: Any, data: Any, policy: Policy, controller: Controller,
    policy_params: Any, task: Task, *, potential: StateFn | None = None,
    terminal: StateFn | None = None,
) -> Trajectory:  # fmt: skip
    """One imagined future (unbatched: every output lacks the leading K axis).

    The arguments are those of :func:`lookahead`, with ``policy_params`` of one rollout.
    """
    horizon, gamma, physics = config.horizon, config.gamma, config.physics

    def body(carry, t):
        d, prev = carry
        u = policy(d.qpos, d.qvel, t, policy_params)
        d = physics(model, d, controller(d.qpos, d.qvel, u), config.substeps)
        cur = object_poses(d.qpos, task.object_qpos)
        r = reward(prev, cur, task.goal, task.radii, config.disturbance)
        # A non-finite action counts too: C MuJoCo zeroes a non-finite ctrl (with a warning)
        # and steps on, where MJX's state turns non-finite.
        ok = jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel)) & jnp.all(jnp.isfinite(u))
        return (d, cur), (d.qpos[task.robot_qpos], cur, u, r, ok)

    init = (data, object_poses(data.qpos, task.object_qpos))
    (last, _), (robot, objects, actions, rewards, ok) = jax.lax.scan(body, init, jnp.arange(horizon))
    bad = ~jnp.all(ok)
    ret = discounted_return(jnp.nan_to_num(rewards), gamma)
    if potential is not None:  # telescoped shaping terms (module docstring)
        ret = ret + gamma**horizon * potential(last.qpos, last.qvel) - potential(data.qpos, data.qvel)
    ret = jnp.where(bad, -jnp.inf, jnp.nan_to_num(ret))
    value = jnp.zeros((), ret.dtype) if terminal is None else terminal(last.qpos, last.qvel)
    value = jnp.where(bad | ~jnp.isfinite(value), -jnp.inf, value)
    return Trajectory(robot, objects, actions, rewards, ret, actions[0], bad, value)


def lookahead(
    config: LookaheadConfig, model: Any, data: Any, policy: Policy, controller: Controller,
    policy_params: Any, task: Task, *, model_fields: dict | None = None,
    potential: StateFn | None = None, terminal: StateFn | None = None,
) -> Trajectory:  # fmt: skip
    """K imagined futures at once: the one place where rollouts are batched.

    Args:
      config: the static settings (:class:`LookaheadConfig`: H, substeps, gamma, batches,
        the reward's weight, the engine).
      model: ``mjx.Model`` of the scene (shared by all K); the first argument of
        ``config.physics``.
      data: ``mjx.Data`` of the current state (shared by all K).
      policy: see :data:`Policy`; it is evaluated on the simulated state every step.
      controller: maps an action to actuator controls.
      policy_params: pytree whose leaves have a leading K axis (weights (K, W), or action
        sequences (K, H, 2)).
      task: what the reward scores (:class:`Task`; shared by all K).
      model_fields: optional ``{name: (K, ...)}`` of ``mjx.Model`` fields, one value per
        rollout: rollout k imagines in ``model.replace(name=value[k], ...)``
        (:mod:`rmpc_jax.variants`).
      potential: optional ``Phi(qpos, qvel) -> ()`` for reward shaping (module docstring);
        it changes ``returns`` only, not ``rewards``.
      terminal: optional ``V(qpos, qvel) -> ()`` of the last state, returned as
        ``Trajectory.terminal`` and not part of the return (RMPC breaks ties of the
        return with it, :mod:`rmpc_jax.planners.sample`).

    Returns:
      A :class:`Trajectory` with leading axis K.
    """
    def one(args):
        p, fields = args
        m = model if fields is None else model.replace(**fields)
        return rollout_one(config, m, data, policy, controller, p, task, potential=potential,
                           terminal=terminal)  # fmt: skip

    k = jax.tree_util.tree_leaves(policy_params)[0].shape[0]
    batch_size = config.batch_size
    if batch_size is None or batch_size >= k:
        return jax.vmap(one)((policy_params, model_fields))
    return jax.lax.map(one, (policy_params, model_fields), batch_size=batch_size)


def cpu_safe_batch(nv: int) -> int:
    """Largest rollout batch whose dense ``nv x nv`` factorizations jaxlib 0.10 runs inline.

    jaxlib's CPU LAPACK kernels run a batch on the calling thread while
    ``batch * cost < 2e5`` FLOP (``GetLapackBatchChunkSize`` in ``lapack_kernels.cc``),
    with a Cholesky costing about ``nv**3 / 3``; larger batches fan out to the intra-op
    pool and can deadlock (see :class:`LookaheadConfig`). Pass the result as ``batch_size``.
    """
    return max(1, int(2e5 // max(1, -(-(nv**3) // 3))) - 1)
