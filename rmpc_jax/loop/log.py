"""Episode logs and the paper's statistics, computed the same way for every world.

* ``success``: the target centre came within the goal tolerance;
* ``steps``: the trajectory length, i.e. control steps until success (or T);
* ``collision_events``: control steps (within ``steps``) in which any non-target object
  moved more than :data:`MOVE_THRESHOLD` or turned more than :data:`TURN_THRESHOLD`;
* ``collision_ratio = collision_events / steps``.

After success the robot is commanded to stop; nothing after success is counted. A host
world that leaves its physical bounds (``diverged``) ends its trajectory there.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

MOVE_THRESHOLD = 0.002  # m per control step
TURN_THRESHOLD = float(np.deg2rad(2.0))  # rad per control step


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class EpisodeLog:
    """One episode (or S of them, with a leading S axis on every field).

    Attributes:
      qpos: (T + 1, nq) joint positions, initial state first.
      actions: (T, 4) executed actions.
      moved: (T,) whether a non-target object moved beyond the thresholds in that step.
      success: () reached the goal.
      steps: () trajectory length: first success step + 1, else the control steps the
        world ran within its bounds (at least 1), i.e. T unless it diverged.
      collision_events: () moved-steps within the trajectory.
      collision_ratio: () ``collision_events / steps``.
      final_distance: () target-goal distance at the end of the trajectory.
      nan_count: () non-finite world states plus planner look-ahead NaNs.
      diverged: () the world left its physical bounds and the episode was ended there
        (host worlds such as :class:`rmpc_jax.loop.PerturbedWorld`; always False in MJX).
    """

    qpos: jax.Array
    actions: jax.Array
    moved: jax.Array
    success: jax.Array
    steps: jax.Array
    collision_events: jax.Array
    collision_ratio: jax.Array
    final_distance: jax.Array
    nan_count: jax.Array
    diverged: jax.Array


def _moved(prev: jax.Array, cur: jax.Array) -> jax.Array:
    """Whether any obstacle (rows 1..) of poses (N, 3) moved or turned beyond the thresholds."""
    d = cur[1:] - prev[1:]
    trans = jnp.sqrt(jnp.sum(d[:, :2] * d[:, :2], axis=-1))
    turn = jnp.abs(jnp.arctan2(jnp.sin(d[:, 2]), jnp.cos(d[:, 2])))
    return jnp.any((trans > MOVE_THRESHOLD) | (turn > TURN_THRESHOLD))


def summarize(qpos, actions, goal, tolerance, object_qpos, nan_count, end=None,
              diverged=False) -> EpisodeLog:
    """Statistics of a logged episode (works on NumPy or JAX arrays of one episode).

    Args:
      qpos: (T + 1, nq) joint positions, initial state first.
      actions: (T, 4) executed actions.
      goal: (2,) goal position.
      tolerance: () goal tolerance (m).
      object_qpos: (N, 3) object qpos addresses, target first.
      nan_count: () planner look-ahead NaNs (non-finite world states are added here).
      end: () control steps the world ran within its bounds (default T); the trajectory
        ends there if the goal was not reached before.
      diverged: () whether the world left its bounds.
    """
    objs = qpos[:, object_qpos]  # (T + 1, N, 3)
    d = jnp.linalg.norm(objs[:, 0, :2] - goal[None, :], axis=-1)  # (T + 1,)
    T = actions.shape[0]
    end = T if end is None else end
    within_bounds = jnp.arange(T) < end
    reached = (d[1:] <= tolerance) & within_bounds  # (T,)
    success = jnp.any(reached)
    steps = jnp.where(success, jnp.argmax(reached) + 1, jnp.maximum(end, 1))
    moves = jax.vmap(_moved)(objs[:-1], objs[1:])
    within = jnp.arange(T) < steps
    events = jnp.sum(moves & within)
    final = d[steps]
    nan = nan_count + jnp.sum(~jnp.all(jnp.isfinite(qpos), axis=-1))
    return EpisodeLog(
        qpos, actions, moves, success, steps.astype(jnp.int32), events.astype(jnp.int32),
        events / steps, final, nan.astype(jnp.int32), jnp.asarray(diverged, jnp.bool_),
    )  # fmt: skip


def planner_nan_count(state) -> jax.Array:
    """The look-ahead NaN count a planner keeps in its state (0 for planners without one)."""
    return getattr(state, "nan_count", jnp.int32(0))


def cut_episode(log: EpisodeLog, goal, tolerance, object_qpos, end: int) -> EpisodeLog:
    """One episode's log (no leading axis) as if its budget had been ``end`` control steps.

    A closed-loop episode does not depend on its budget before the budget ends it, so the
    first ``end`` steps of a longer episode are the episode of budget ``end``. A host world
    that diverged within them still ends there.

    Args:
      log: an :class:`EpisodeLog` of T >= ``end`` control steps.
      goal: (2,) goal position.
      tolerance: () goal tolerance (m).
      object_qpos: (N, 3) object qpos addresses, target first.
      end: the budget, at most T.
    """
    T = log.actions.shape[0]
    if not 1 <= end <= T:
        raise ValueError(f"end: must lie in [1, {T}], got {end}")
    qpos = np.asarray(log.qpos)
    world_end = int(log.steps) if bool(log.diverged) else T
    planner_nan = int(log.nan_count) - int(np.sum(~np.all(np.isfinite(qpos), axis=-1)))
    return summarize(qpos[: end + 1], np.asarray(log.actions)[:end], goal, tolerance, object_qpos,
                     planner_nan, end=min(end, world_end), diverged=world_end <= end and bool(log.diverged))  # fmt: skip
