"""Closed-loop episodes: a planner drives a world for up to T control steps.

Two kinds of world:

* ``"mjx"`` (default): the planning model itself, stepped in MJX. The whole episode is one
  ``lax.scan`` and S scenes of a template run at once with :func:`run_episodes`.
* a host world (any object with ``reset() -> Observation``, ``step(ctrl) -> Observation``),
  such as the perturbed C MuJoCo world of ``experiments.sim_eval``; the loop runs in Python
  around the jitted planner step.

Statistics, as in the paper's evaluation:

* ``success``: the target centre came within the goal tolerance;
* ``steps``: the trajectory length, i.e. control steps until success (or T);
* ``collision_events``: control steps (within ``steps``) in which any non-target object
  moved more than 2 mm or turned more than 2 degrees;
* ``collision_ratio = collision_events / steps``.

After success the robot is commanded to stop; nothing after success is counted.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from rmpc_jax.planners.base import Observation, Planner, SceneParams, scene_params
from rmpc_jax.rollout import physics_step
from rmpc_jax.sharding import shard_leading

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
      steps: () trajectory length (first success step + 1, or T).
      collision_events: () moved-steps within the trajectory.
      collision_ratio: () ``collision_events / steps``.
      final_distance: () target-goal distance at the end of the trajectory.
      nan_count: () non-finite world states plus planner look-ahead NaNs.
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


def _moved(prev: jax.Array, cur: jax.Array) -> jax.Array:
    """Whether any obstacle (rows 1..) of poses (N, 3) moved or turned beyond the thresholds."""
    d = cur[1:] - prev[1:]
    trans = jnp.sqrt(jnp.sum(d[:, :2] * d[:, :2], axis=-1))
    turn = jnp.abs(jnp.arctan2(jnp.sin(d[:, 2]), jnp.cos(d[:, 2])))
    return jnp.any((trans > MOVE_THRESHOLD) | (turn > TURN_THRESHOLD))


def summarize(qpos, actions, goal, tolerance, object_qpos, nan_count) -> EpisodeLog:
    """Statistics of a logged episode (works on NumPy or JAX arrays of one episode)."""
    objs = qpos[:, object_qpos]  # (T + 1, N, 3)
    d = jnp.linalg.norm(objs[:, 0, :2] - goal[None, :], axis=-1)  # (T + 1,)
    T = actions.shape[0]
    reached = d[1:] <= tolerance  # (T,)
    success = jnp.any(reached)
    steps = jnp.where(success, jnp.argmax(reached) + 1, T)
    moved = jax.vmap(_moved)(objs[:-1], objs[1:])
    within = jnp.arange(T) < steps
    events = jnp.sum(moved & within)
    final = d[steps]
    nan = nan_count + jnp.sum(~jnp.all(jnp.isfinite(qpos), axis=-1))
    return EpisodeLog(
        qpos, actions, moved, success, steps.astype(jnp.int32), events.astype(jnp.int32),
        events / steps, final, nan.astype(jnp.int32),
    )  # fmt: skip


def _nan_of(state) -> jax.Array:
    return getattr(state, "nan_count", jnp.int32(0))


def episode_fn(planner: Planner, T: int):
    """The pure episode ``(params, key) -> EpisodeLog`` in the MJX world (jit or vmap it)."""
    spec = planner.spec
    oq = spec.oq()

    def run(params: SceneParams, key: jax.Array) -> EpisodeLog:
        state = planner.init(key, params)
        goal, tol = params.arrays.goal, params.arrays.tolerance

        def body(carry, _):
            d, state, done = carry
            obs = Observation(d.qpos, d.qvel)
            u, state = planner.step(state, obs)
            u = jnp.where(done, jnp.zeros_like(u), u)
            ctrl = spec.robot.action_to_ctrl(spec.robot_params, u)
            d = physics_step(params.model, d, ctrl, spec.substeps)
            reached = jnp.linalg.norm(d.qpos[oq[0, :2]] - goal) <= tol
            return (d, state, done | reached), (d.qpos, u)

        (_, state, _), (qs, us) = jax.lax.scan(
            body, (params.data, state, jnp.bool_(False)), None, length=T
        )
        qpos = jnp.concatenate([params.data.qpos[None], qs], axis=0)
        return summarize(qpos, us, goal, tol, oq, _nan_of(state))

    return run


def run_episode(compiled, planner: Planner, world: Any = "mjx", T: int = 60, key=None,
                params: SceneParams | None = None) -> EpisodeLog:
    """Run one closed-loop episode.

    Args:
      compiled: the compiled scene (its params are used unless ``params`` is given).
      planner: from :func:`rmpc_jax.planners.make_planner` for this template.
      world: ``"mjx"`` or a host world (see the module docstring).
      T: maximum control steps.
      key: PRNG key (default ``PRNGKey(0)``).
      params: traced inputs of another scene of the same template.
    """
    key = jax.random.PRNGKey(0) if key is None else key
    params = scene_params(compiled) if params is None else params
    if T < 1:
        raise ValueError(f"T: must be >= 1, got {T}")
    if isinstance(world, str):
        if world != "mjx":
            raise ValueError(f"world: unknown {world!r}; known: 'mjx' or a host world object")
        return jax.jit(episode_fn(planner, T))(params, key)
    return run_host_episode(planner, world, T, key, params)


def run_host_episode(planner: Planner, world: Any, T: int, key, params: SceneParams,
                     step_fn=None, on_step=None) -> EpisodeLog:
    """Run the jitted planner against a host world (e.g. C MuJoCo) in a Python loop.

    ``step_fn`` is a pre-jitted ``planner.step`` to share across episodes; ``on_step``, if
    given, is called as ``on_step(world, obs)`` before every planner step and may return a
    replacement observation (used to rebuild the planner's view from perception).
    """
    step_fn = jax.jit(planner.step) if step_fn is None else step_fn
    state = planner.init(key, params)
    return _host_loop(planner.spec, [world], T, state, step_fn, params,
                      None if on_step is None else [on_step], batched=False)


def run_host_episodes(planner: Planner, worlds: list, T: int, keys: jax.Array,
                      params: SceneParams, step_fn=None, on_step=None) -> EpisodeLog:
    """S host-world episodes at once: one batched planner call per control step.

    The S worlds (C MuJoCo, say) are stepped one after another on the host; the planner
    plans for all of them in one jitted ``vmap`` of its ``step``, so a GPU sees one large
    call per control step instead of S small ones.

    Args:
      planner: the template's planner.
      worlds: S host worlds of scenes of that template.
      T: control steps.
      keys: (S, 2) PRNG keys.
      params: the S scenes' params stacked along a leading axis (:func:`stack_params`).
      step_fn: a pre-jitted ``jax.vmap(planner.step)`` to share across batches.
      on_step: optional list of S hooks, as in :func:`run_host_episode`.

    Returns:
      An :class:`EpisodeLog` with a leading S axis.
    """
    if len(worlds) != keys.shape[0]:
        raise ValueError(f"keys: {keys.shape[0]} keys for {len(worlds)} worlds")
    step_fn = jax.jit(jax.vmap(planner.step)) if step_fn is None else step_fn
    state = jax.jit(jax.vmap(planner.init))(keys, params)
    return _host_loop(planner.spec, worlds, T, state, step_fn, params, on_step, batched=True)


def _host_loop(spec, worlds, T, state, step_fn, params, hooks, batched) -> EpisodeLog:
    """The Python control loop shared by the host-world runners."""
    S = len(worlds)
    goal = np.asarray(params.arrays.goal).reshape(S, 2)
    tol = np.asarray(params.arrays.tolerance).reshape(S)
    oq = spec.oq()
    obs = [w.reset() for w in worlds]
    qs, us = [[np.asarray(w.planar_qpos())] for w in worlds], [[] for _ in worlds]
    done = np.zeros(S, bool)
    to_ctrl = jax.jit(jax.vmap(lambda a: spec.robot.action_to_ctrl(spec.robot_params, a)))
    for _ in range(T):
        seen = [h(w, o) for h, w, o in zip(hooks, worlds, obs)] if hooks else obs
        if batched:
            batch = Observation(jnp.stack([o.qpos for o in seen]), jnp.stack([o.qvel for o in seen]))
            u, state = step_fn(state, batch)
        else:
            u, state = step_fn(state, seen[0])
            u = u[None]
        u = np.where(done[:, None], 0.0, np.asarray(u, np.float32))
        ctrl = np.asarray(to_ctrl(jnp.asarray(u)))
        for i, w in enumerate(worlds):
            obs[i] = w.step(ctrl[i])
            q = np.asarray(w.planar_qpos())
            qs[i].append(q)
            us[i].append(u[i])
            done[i] = done[i] or bool(np.linalg.norm(q[oq[0, :2]] - goal[i]) <= tol[i])
    nan = np.broadcast_to(np.asarray(_nan_of(state)).reshape(-1), (S,))
    logs = jax.vmap(summarize, in_axes=(0, 0, 0, 0, None, 0))(
        jnp.asarray(np.array(qs)), jnp.asarray(np.array(us)), jnp.asarray(goal), jnp.asarray(tol),
        oq, jnp.asarray(nan, jnp.int32),
    )  # fmt: skip
    return logs if batched else jax.tree_util.tree_map(lambda x: x[0], logs)


class MjxWorld:
    """A host world backed by jitted MJX physics of the planning model itself.

    Lets a Python loop drive a jitted planner step in the ideal world, so that one compiled
    ``step`` serves both single calls and whole episodes.
    """

    def __init__(self, params: SceneParams, substeps: int, _physics=None):
        self.params = params
        self.substeps = substeps
        self._physics = _physics or jax.jit(physics_step, static_argnums=3)
        self.data = params.data

    def reset(self) -> Observation:
        """Back to the scene's initial state."""
        self.data = self.params.data
        return Observation(self.data.qpos, self.data.qvel)

    def step(self, ctrl) -> Observation:
        """Apply ``ctrl`` for one control step."""
        self.data = self._physics(self.params.model, self.data, jnp.asarray(ctrl), self.substeps)
        return Observation(self.data.qpos, self.data.qvel)

    def planar_qpos(self) -> np.ndarray:
        """Planar joint state (nq,) in the planner's layout."""
        return np.asarray(self.data.qpos)


def stack_params(params_list: list[SceneParams]) -> SceneParams:
    """Stack S scenes' params along a new leading axis (they must share a template).

    Leaves are stacked under the first scene's tree structure: MJX keeps NumPy arrays as
    static metadata, and some JAX versions compare those by identity, not value.
    """
    flat = [jax.tree_util.tree_flatten(p) for p in params_list]
    treedef = flat[0][1]
    if any(len(leaves) != len(flat[0][0]) for leaves, _ in flat):
        raise ValueError("params_list: scenes of different templates cannot be stacked")
    stacked = [jnp.stack(xs) for xs in zip(*(leaves for leaves, _ in flat))]
    return jax.tree_util.tree_unflatten(treedef, stacked)


def shard_scenes(tree, devices=None):
    """Place a pytree with a leading S axis so that S is split across ``devices``.

    Uses a one-axis ``jax.sharding.Mesh`` (axis name ``"s"``) and ``NamedSharding``
    (:func:`rmpc_jax.sharding.shard_leading`); a jitted ``vmap`` over S then runs each
    device's share of the scenes locally (episodes are independent, so no communication is
    needed). S must be a multiple of the device count. On several hosts, call
    ``jax.distributed.initialize()`` first and pass ``jax.devices()`` (all hosts' devices):
    the same code shards over the whole cluster.

    Args:
      tree: pytree whose leaves have a leading S axis.
      devices: devices to use (default: all local devices).
    """
    devices = jax.local_devices() if devices is None else devices
    return shard_leading(tree, devices, "s", "scenes: S")


def run_episodes(compiled_list, planner: Planner, T: int = 60, key=None, episode=None) -> EpisodeLog:
    """S episodes of one template at once: ``vmap`` over scenes of the scanned episode.

    Args:
      compiled_list: S compiled scenes with the same template as ``planner``.
      planner: the template's planner.
      T: control steps.
      key: PRNG key, split per scene.
      episode: a pre-jitted ``jax.vmap(episode_fn(planner, T))`` to reuse across batches.

    Returns:
      An :class:`EpisodeLog` with a leading S axis.
    """
    templates = {c.template for c in compiled_list}
    if len(templates) != 1:
        raise ValueError(f"compiled_list: scenes span {len(templates)} templates; group them first")
    key = jax.random.PRNGKey(0) if key is None else key
    keys = jax.random.split(key, len(compiled_list))
    params = stack_params([scene_params(c) for c in compiled_list])
    fn = jax.jit(jax.vmap(episode_fn(planner, T))) if episode is None else episode
    return fn(params, keys)
