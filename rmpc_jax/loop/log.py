"""Episode logs and the paper's statistics, computed the same way for every world.

* ``success``: the target centre came within the goal tolerance;
* ``steps``: the trajectory length, i.e. control steps until success (or T);
* ``collision_events``: control steps (within ``steps``) in which any non-target object
  moved more than :data:`MOVE_THRESHOLD` or turned more than :data:`TURN_THRESHOLD`;
* ``collision_ratio = collision_events / steps``.

After success the robot is commanded to stop; nothing after success is counted.

A world *diverges* when its state becomes non-finite (any ``qpos`` or ``qvel`` of the
robot or an object, in every world) or, in a host world, leaves its physical bounds
(:class:`rmpc_jax.loop.PerturbedWorld`). It is stepped no further and its log repeats its
last state before that, so logged states are finite; the episode is no success (a world
ends at its success, so it cannot diverge after one), its final distance is that of the
last state, and its trajectory ends at control step t (0-based) where it diverged:

* non-finite: the trajectory is the t + 1 steps up to and with step t, which counts as a
  collision event (``moved``): the poses it left are undefined. Such an episode is never
  collision-free, nor does it gain collision-free steps that it never ran;
* out of bounds: the trajectory is the t steps within them (at least 1), with their
  collision events (world version 3 as its studies ran).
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
      qpos: (T + 1, nq) joint positions, initial state first; finite: after a
        divergence they repeat the last state before it.
      actions: (T, 4) executed actions (zero after the episode ended).
      moved: (T,) whether a non-target object moved beyond the thresholds in that step;
        the step into a non-finite state counts as moved.
      success: () reached the goal (not in a diverged episode).
      steps: () trajectory length: first success step + 1; else, if the world diverged,
        as the module docstring says; else T.
      collision_events: () moved-steps within the trajectory.
      collision_ratio: () ``collision_events / steps``, above 0 when ``nonfinite``.
      final_distance: () target-goal distance at the end of the trajectory, at the last
        state before a divergence.
      nan_count: () planner look-ahead NaNs, plus 1 when ``nonfinite``.
      diverged: () the world diverged (module docstring) and the episode ended there.
      nonfinite: () it diverged because its state became non-finite.
      tied: (T,) whether the planner's look-ahead returns were all tied at that step (RMPC's
        ``tied_count`` went up; never for planners that keep none).
      tied_steps: () tied steps within the trajectory.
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
    nonfinite: jax.Array
    tied: jax.Array
    tied_steps: jax.Array


def _moved(prev: jax.Array, cur: jax.Array) -> jax.Array:
    """Whether any obstacle (rows 1..) of poses (N, 3) moved or turned beyond the thresholds.

    A non-finite displacement is not within them: it counts as moved.
    """
    d = cur[1:] - prev[1:]
    trans = jnp.sqrt(jnp.sum(d[:, :2] * d[:, :2], axis=-1))
    turn = jnp.abs(jnp.arctan2(jnp.sin(d[:, 2]), jnp.cos(d[:, 2])))
    return jnp.any(~(trans <= MOVE_THRESHOLD) | ~(turn <= TURN_THRESHOLD))


def summarize(qpos, actions, goal, tolerance, object_qpos, nan_count, end=None,
              diverged=False, tied=None) -> EpisodeLog:
    """Statistics of a logged episode (works on NumPy or JAX arrays of one episode).

    A non-finite row ``qpos[t + 1]`` marks the control step t in which the world's state
    became non-finite (the runners write one for a non-finite ``qvel`` too): the log
    returned repeats ``qpos[t]`` from there on, and the episode diverged there (module
    docstring), unless it had succeeded or ended (``end``) before.

    Args:
      qpos: (T + 1, nq) joint positions, initial state first (finite).
      actions: (T, 4) executed actions.
      goal: (2,) goal position.
      tolerance: () goal tolerance (m).
      object_qpos: (N, 3) object qpos addresses, target first.
      nan_count: () planner look-ahead NaNs.
      end: () control steps the world ran within its bounds (default T); the trajectory
        ends there if the goal was not reached before.
      diverged: () whether the world left its bounds.
      tied: (T,) whether the planner's look-ahead returns were all tied at each step
        (default: never); :func:`tied_steps_of` makes it from the planner's counts.
    """
    T = actions.shape[0]
    end = T if end is None else end
    bad = ~jnp.all(jnp.isfinite(qpos[1:]), axis=-1)  # (T,) step t left a non-finite state
    first = jnp.where(jnp.any(bad), jnp.argmax(bad), T)
    # From the first non-finite state on, the last finite state (a copy of every finite row).
    qpos = jnp.where((jnp.arange(T + 1) > first)[:, None], qpos[first], qpos)
    nonfinite = first < end
    end = jnp.minimum(end, first)
    objs = qpos[:, object_qpos]  # (T + 1, N, 3)
    d = jnp.linalg.norm(objs[:, 0, :2] - goal[None, :], axis=-1)  # (T + 1,)
    within_bounds = jnp.arange(T) < end
    reached = (d[1:] <= tolerance) & within_bounds  # (T,)
    success = jnp.any(reached)
    nonfinite = nonfinite & ~success
    steps = jnp.where(success, jnp.argmax(reached) + 1,
                      jnp.where(nonfinite, end + 1, jnp.maximum(end, 1)))  # fmt: skip
    moves = jax.vmap(_moved)(objs[:-1], objs[1:]) | (nonfinite & (jnp.arange(T) == end))
    within = jnp.arange(T) < steps
    events = jnp.sum(moves & within)
    final = d[steps]
    nan = nan_count + nonfinite
    tied = jnp.zeros(T, jnp.bool_) if tied is None else jnp.asarray(tied, jnp.bool_)
    return EpisodeLog(
        qpos, actions, moves, success, steps.astype(jnp.int32), events.astype(jnp.int32),
        events / steps, final, nan.astype(jnp.int32), jnp.asarray(diverged, jnp.bool_) | nonfinite,
        nonfinite, tied, jnp.sum(tied & within).astype(jnp.int32),
    )  # fmt: skip


def planner_nan_count(state) -> jax.Array:
    """The look-ahead NaN count a planner keeps in its state (0 for planners without one)."""
    return getattr(state, "nan_count", jnp.int32(0))


def planner_tied_count(state) -> jax.Array:
    """The count of steps with all look-ahead returns tied a planner keeps (0 without one)."""
    return getattr(state, "tied_count", jnp.int32(0))


def tied_steps_of(counts: jax.Array) -> jax.Array:
    """Per-step tie flags (T,) from the planner's ``tied_count`` after each of T steps (T,)."""
    return jnp.diff(counts, prepend=jnp.zeros_like(counts[:1])) > 0


def cut_episode(log: EpisodeLog, goal, tolerance, object_qpos, end: int) -> EpisodeLog:
    """One episode's log (no leading axis) as if its budget had been ``end`` control steps.

    A closed-loop episode does not depend on its budget before the budget ends it, so the
    first ``end`` steps of a longer episode are the episode of budget ``end``. A world that
    diverged within them still ends there.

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
    qpos = np.array(log.qpos)
    nonfinite = bool(log.nonfinite)
    if nonfinite and int(log.steps) <= end:
        qpos[int(log.steps)] = np.nan  # the state that went non-finite, within the budget
    out_of_bounds = bool(log.diverged) and not nonfinite
    world_end = int(log.steps) if out_of_bounds else T
    planner_nan = int(log.nan_count) - nonfinite
    return summarize(qpos[: end + 1], np.asarray(log.actions)[:end], goal, tolerance, object_qpos,
                     planner_nan, end=min(end, world_end), diverged=world_end <= end and out_of_bounds,
                     tied=np.asarray(log.tied)[:end])  # fmt: skip
