"""Episodes in the ideal world, the planning model itself stepped in MJX.

:func:`run_episode` and :func:`run_episodes` run whole episodes as one loop (:func:`episode_fn`),
one scene or S scenes of a template at once; :class:`MjxWorld` is the same world behind
the host-world interface, for Python loops around a jitted planner step.
:func:`stack_params` and :func:`shard_scenes` batch S scenes and spread them over devices.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from rmpc_jax.loop.host import run_host_episode
from rmpc_jax.loop.jitted import jit_episode, jit_physics
from rmpc_jax.loop.log import EpisodeLog
from rmpc_jax.loop.scan import episode_fn
from rmpc_jax.planners import Observation, Planner, SceneParams, scene_params
from rmpc_jax.sharding import shard_leading

__all__ = ["MjxWorld", "episode_fn", "run_episode", "run_episodes", "shard_scenes", "stack_params"]


def run_episode(compiled, planner: Planner, world: Any = "mjx", T: int = 60, key=None,
                params: SceneParams | None = None) -> EpisodeLog:
    """Run one closed-loop episode.

    Args:
      compiled: the compiled scene (its params are used unless ``params`` is given).
      planner: from :func:`rmpc_jax.planners.make_planner` for this template.
      world: ``"mjx"`` (the looped episode, jitted once per planner and T by
        :func:`rmpc_jax.loop.jit_episode`) or a host world (:mod:`rmpc_jax.loop.host`).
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
        return jit_episode(planner, T)(params, key)
    return run_host_episode(planner, world, T, key, params)


def run_episodes(compiled_list, planner: Planner, T: int = 60, key=None, episode=None) -> EpisodeLog:
    """S episodes of one template at once: ``vmap`` over scenes of the looped episode.

    The batch runs until its last episode succeeds or T steps have run.

    Args:
      compiled_list: S compiled scenes with the same template as ``planner``.
      planner: the template's planner.
      T: control steps.
      key: PRNG key, split per scene.
      episode: a jitted ``jax.vmap(episode_fn(planner, T))`` of the caller's (default
        :func:`rmpc_jax.loop.jit_episode` ``(planner, T, batched=True)``).

    Returns:
      An :class:`EpisodeLog` with a leading S axis.
    """
    templates = {c.template for c in compiled_list}
    if len(templates) != 1:
        raise ValueError(f"compiled_list: scenes span {len(templates)} templates; group them first")
    key = jax.random.PRNGKey(0) if key is None else key
    keys = jax.random.split(key, len(compiled_list))
    params = stack_params([scene_params(c) for c in compiled_list])
    fn = jit_episode(planner, T, batched=True) if episode is None else episode
    return fn(params, keys)


class MjxWorld:
    """A host world backed by jitted MJX physics of the planning model itself.

    Lets a Python loop drive a jitted planner step in the ideal world, so that one compiled
    ``step`` serves both single calls and whole episodes.

    Args:
      params: the scene's traced inputs (its ``model`` and initial ``data``).
      substeps: physics steps per control step.
      physics: ``(model, data, ctrl, substeps) -> data`` (default
        :func:`rmpc_jax.loop.jit_physics`).

    Attributes:
      nonfinite: whether, since :meth:`reset`, a control step ended with a non-finite
        ``qpos`` or ``qvel``: the host loop ends the episode.
    """

    def __init__(self, params: SceneParams, substeps: int, physics=None):
        self.params = params
        self.substeps = substeps
        self._physics = jit_physics() if physics is None else physics
        self.data = params.data
        self.nonfinite = False

    @property
    def diverged(self) -> bool:
        """``nonfinite``: MJX has no other bounds."""
        return self.nonfinite

    def reset(self) -> Observation:
        """Back to the scene's initial state."""
        self.data = self.params.data
        self.nonfinite = False
        return Observation(self.data.qpos, self.data.qvel)

    def step(self, ctrl) -> Observation:
        """Apply ``ctrl`` for one control step."""
        self.data = self._physics(self.params.model, self.data, jnp.asarray(ctrl), self.substeps)
        finite = np.all(np.isfinite(self.data.qpos)) and np.all(np.isfinite(self.data.qvel))
        self.nonfinite = self.nonfinite or not bool(finite)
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
    shapes = [[np.shape(x) for x in leaves] for leaves, _ in flat]
    if any(s != shapes[0] for s in shapes):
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
