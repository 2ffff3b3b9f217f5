"""Host worlds and the Python control loop that drives a jitted planner against them.

A host world is any object with

* ``reset() -> Observation`` and ``step(ctrl) -> Observation``;
* ``planar_qpos() -> (nq,)``, the true state in the planner's layout (what is logged);
* optionally ``diverged``, True once its state has left its physical bounds, and
  ``nonfinite``, True once its state (any ``qpos`` or ``qvel``) has become non-finite: the
  episode then ends at the last state before (:mod:`rmpc_jax.loop.log`). A non-finite
  ``planar_qpos()`` counts as ``nonfinite`` in any world.

:class:`PerturbedWorld` is the real-robot proxy of the evaluation: C MuJoCo, objects on
free joints standing on a floor with their full 3D shapes (they can tip), object friction
and mass drawn within +-30% of nominal. The planner keeps planning in MJX with nominal
parameters on planar joints; it observes the world through :meth:`PerturbedWorld.observe`
with pose noise (sigma 5 mm and 2 degrees), i.e. its scene is rebuilt every control step
from noisy object poses.

:func:`run_host_episode` and :func:`run_host_episodes` run the loop for one world or S
worlds of a template (one batched planner call per control step); both take their jitted
functions from :func:`rmpc_jax.loop.jit_planner` unless given their own.
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from rmpc_jax.loop.jitted import jit_planner
from rmpc_jax.loop.log import EpisodeLog, planner_nan_count, planner_tied_count, summarize
from rmpc_jax.planners import Observation, Planner, SceneParams
from rmpc_jax.scene import TIMESTEP, CompiledScene, initial_qpos, scene_mjcf

PERTURBATION = 0.3  # relative range of friction and mass
# 3 (2026-12-19): a world ends at its success (the host loop observes, plans for and steps
#   it no further), so tipped, world_resets, diverged and the planner's nan_count are
#   counted up to the success step, as in the MJX world; success, steps, collisions, the
#   final distance and the paths are those of version 2;
# 2: each floor contact takes the object's (perturbed) friction (scene.mjcf.FREE_PRIORITY);
# 1 (before 2026-12-16): every object slid on the floor at the floor's friction, 1.
WORLD_VERSION = 3
POS_NOISE = 0.005  # m
YAW_NOISE = float(np.deg2rad(2.0))  # rad

# Physical bounds of a PerturbedWorld: the robot drives at most 0.3 m/s and pushed or
# tipping objects move at about that, so a body beyond either bound means that the
# simulation has diverged (finite, but far from anything physical).
DIVERGED_SPEED = 10.0  # m/s, linear speed of the robot or of any object
DIVERGED_MARGIN = 5.0  # m, distance of the robot or of any object outside the workspace

_BAD_STATE = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
)


def _yaw(quat: np.ndarray) -> float:
    w, x, y, z = quat
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


class PerturbedWorld:
    """C MuJoCo world with perturbed physics and noisy observations.

    Args:
      compiled: the planner's compiled scene (nominal model, planar layout).
      rng: ``numpy.random.Generator`` for the perturbation and the observation noise.
      substeps: planner control substeps (the world runs 4x finer steps for the 3D contacts).
      noise: whether observations carry pose noise.

    Attributes:
      resets: how often since :meth:`reset` C MuJoCo found the state unstable (a
        non-finite or huge ``qpos``/``qvel``/``qacc``, e.g. a tipped object wedged under the
        bumper) and reset it; episodes with ``resets > 0`` are not physical after that step
        and are flagged by ``experiments.sim_eval`` (``world_resets``).
      diverged: whether, since :meth:`reset`, a control step ended with the robot or an
        object faster than :data:`DIVERGED_SPEED` or farther than :data:`DIVERGED_MARGIN`
        outside the workspace, or with a non-finite state: the host loop ends the episode.
      nonfinite: whether, since :meth:`reset`, a control step ended with a non-finite
        ``qpos`` or ``qvel`` (then also ``diverged``).
    """

    def __init__(self, compiled: CompiledScene, rng: np.random.Generator, substeps: int,
                 noise: bool = True):
        self.compiled = compiled
        self.rng = rng
        self.noise = noise
        self.model = mujoco.MjModel.from_xml_string(scene_mjcf(compiled.scene, "free"))
        self.steps_per_control = int(round(substeps * TIMESTEP / self.model.opt.timestep))
        n = compiled.num_objects
        self.bodies = [self.model.body(f"obj{k}").id for k in range(n)]
        geoms = [self.model.geom(f"obj{k}_geom").id for k in range(n)]
        for b, g in zip(self.bodies, geoms):
            f = rng.uniform(1 - PERTURBATION, 1 + PERTURBATION)
            m = rng.uniform(1 - PERTURBATION, 1 + PERTURBATION)
            self.model.geom_friction[g, 0] *= f
            self.model.body_mass[b] *= m
            self.model.body_inertia[b] *= m
        self.jnt = [self.model.joint(f"obj{k}_free") for k in range(n)]
        self.nr = compiled.robot.nq
        ws = compiled.scene.workspace
        self._lo = np.array([ws.x[0], ws.y[0], 0.0]) - DIVERGED_MARGIN
        self._hi = np.array([ws.x[1], ws.y[1], 0.0]) + DIVERGED_MARGIN
        self.data = mujoco.MjData(self.model)
        self.resets = 0
        self.diverged = False
        self.nonfinite = False

    def reset(self) -> Observation:
        """Back to the scene's initial state; returns the (noisy) observation."""
        mujoco.mj_resetData(self.model, self.data)
        self.resets = 0
        self.diverged = False
        self.nonfinite = False
        self.data.qpos[:] = initial_qpos(self.compiled.scene, "free")
        mujoco.mj_forward(self.model, self.data)
        return self.observe()

    def planar_qpos(self) -> np.ndarray:
        """True state in the planner's planar layout (nq,): robot, then (x, y, yaw) per object."""
        q = [self.data.qpos[: self.nr]]
        for j in self.jnt:
            a = j.qposadr[0]
            p = self.data.qpos[a : a + 7]
            q.append(np.array([p[0], p[1], _yaw(p[3:7])]))
        return np.concatenate(q)

    def planar_qvel(self) -> np.ndarray:
        """True planar velocities (nv,) in the planner's layout."""
        v = [self.data.qvel[: self.nr]]
        for j in self.jnt:
            a = j.dofadr[0]
            d = self.data.qvel[a : a + 6]
            v.append(np.array([d[0], d[1], d[5]]))
        return np.concatenate(v)

    def observe(self) -> Observation:
        """The planner's view: planar state with pose noise on the objects."""
        q = self.planar_qpos().copy()
        if self.noise:
            oq = self.compiled.object_qpos
            q[oq[:, :2]] += self.rng.normal(0, POS_NOISE, oq[:, :2].shape)
            q[oq[:, 2]] += self.rng.normal(0, YAW_NOISE, oq[:, 2].shape)
        return Observation(jnp.asarray(q, jnp.float32), jnp.asarray(self.planar_qvel(), jnp.float32))

    def step(self, ctrl) -> Observation:
        """Apply ``ctrl`` for one control step."""
        self.data.ctrl[:] = np.asarray(ctrl)
        for _ in range(self.steps_per_control):
            mujoco.mj_step(self.model, self.data)
            w = self.data.warning
            if any(w[k].number for k in _BAD_STATE):
                # MuJoCo found a non-finite or huge state and reset mjData to the model's
                # defaults; the episode's trajectory is no longer physical from here on.
                self.resets += 1
                for k in _BAD_STATE:
                    w[k].number = 0
        finite = bool(np.all(np.isfinite(self.data.qpos)) and np.all(np.isfinite(self.data.qvel)))
        self.nonfinite = self.nonfinite or not finite
        self.diverged = self.diverged or not finite or self._out_of_bounds()
        return self.observe()

    def _out_of_bounds(self) -> bool:
        """Whether the robot or an object of a finite state is beyond the physical bounds."""
        q, v = self.data.qpos, self.data.qvel
        pos = [np.array([q[0], q[1], 0.0])]  # the robot's slide joints are its world x, y
        vel = [np.array([v[0], v[1], 0.0])]
        for j in self.jnt:
            pos.append(q[j.qposadr[0] : j.qposadr[0] + 3])
            vel.append(v[j.dofadr[0] : j.dofadr[0] + 3])
        pos, vel = np.array(pos), np.array(vel)  # (N + 1, 3) each
        outside = np.any((pos < self._lo) | (pos > self._hi))
        return bool(outside or np.any(np.linalg.norm(vel, axis=1) > DIVERGED_SPEED))

    def tipped(self) -> np.ndarray:
        """(N,) whether each object's up axis has tilted more than 30 degrees from upright."""
        out = []
        for b in self.bodies:
            z = self.data.xmat[b].reshape(3, 3)[:, 2]
            out.append(abs(z[2]) < math.cos(math.radians(30)))
        return np.array(out)


def run_host_episode(planner: Planner, world: Any, T: int, key, params: SceneParams,
                     step_fn=None, on_step=None) -> EpisodeLog:
    """Run the jitted planner against a host world (e.g. C MuJoCo) in a Python loop.

    Args:
      planner: the template's planner.
      world: a host world (module docstring).
      T: control steps.
      key: (2,) PRNG key.
      params: the scene's params (:func:`rmpc_jax.planners.scene_params`).
      step_fn: a jitted ``planner.step`` of the caller's (default
        :func:`rmpc_jax.loop.jit_planner` ``(planner).step``).
      on_step: if given, called as ``on_step(world, obs)`` before every planner step; it
        may return a replacement observation (used to rebuild the planner's view from
        perception).
    """
    jitted = jit_planner(planner)
    step_fn = jitted.step if step_fn is None else step_fn
    state = jitted.init(key, params)
    return _host_loop(planner.spec, [world], T, state, step_fn, jitted.to_ctrl, params,
                      None if on_step is None else [on_step], batched=False)


def run_host_episodes(planner: Planner, worlds: list, T: int, keys: jax.Array,
                      params: SceneParams, step_fn=None, on_step=None) -> EpisodeLog:
    """S host-world episodes at once: one batched planner call per control step.

    The S worlds (C MuJoCo, say) are stepped one after another on the host; the planner
    plans for all of them in one jitted ``vmap`` of its ``step``, so a GPU sees one large
    call per control step instead of S small ones.

    The planner's batch B may be larger than S, so that a last, smaller chunk of scenes
    reuses the step compiled for a full one: rows S.. of ``keys`` and ``params`` must then
    be copies of row S - 1, and they plan for copies of the last world's observation. No
    world is stepped or observed for them. Their rows are exactly what copies of the last
    world would give, and rows 0..S-1 do not depend on them (the planner is vmapped).

    Args:
      planner: the template's planner.
      worlds: S host worlds of scenes of that template.
      T: control steps.
      keys: (B, 2) PRNG keys, B >= S.
      params: the B scenes' params stacked along a leading axis
        (:func:`rmpc_jax.loop.stack_params`).
      step_fn: a jitted ``jax.vmap(planner.step)`` of the caller's (default
        :func:`rmpc_jax.loop.jit_planner` ``(planner).batched_step``).
      on_step: optional list of S hooks, as in :func:`run_host_episode`.

    Returns:
      An :class:`EpisodeLog` with a leading S axis.
    """
    if not 1 <= len(worlds) <= keys.shape[0]:
        raise ValueError(f"keys: {keys.shape[0]} keys for {len(worlds)} worlds; "
                         "need one per world, or more to pad the batch")  # fmt: skip
    if on_step is not None and len(on_step) != len(worlds):
        raise ValueError(f"on_step: {len(on_step)} hooks for {len(worlds)} worlds")
    jitted = jit_planner(planner)
    step_fn = jitted.batched_step if step_fn is None else step_fn
    state = jitted.batched_init(keys, params)
    return _host_loop(planner.spec, worlds, T, state, step_fn, jitted.to_ctrl, params, on_step,
                      batched=True)


def _host_loop(spec, worlds, T, state, step_fn, to_ctrl, params, hooks, batched) -> EpisodeLog:
    """The Python control loop shared by the host-world runners.

    A world ends at its success, as the MJX world's episode does
    (:func:`rmpc_jax.loop.scan.episode_fn`): it is observed and stepped no further, its log
    repeats the success state with zero actions, and its planner NaNs are those counted up
    to that step; the loop ends when every world has ended. A world that diverges is stepped
    no further either: its log repeats its last state within bounds, with zero actions, and
    its trajectory ends at that state; where its state became non-finite, the row of that
    step is NaN, which :func:`~rmpc_jax.loop.log.summarize` turns into that divergence.
    """
    S = len(worlds)
    goal = np.asarray(params.arrays.goal).reshape(-1, 2)
    pad = goal.shape[0] - S if batched else 0  # planner rows that copy the last world
    goal = goal[:S]
    tol = np.asarray(params.arrays.tolerance).reshape(-1)[:S]
    oq = spec.oq()
    obs = [w.reset() for w in worlds]
    seen = list(obs)
    qs, us = [[np.asarray(w.planar_qpos())] for w in worlds], [[] for _ in worlds]
    done = np.zeros(S, bool)
    alive = np.ones(S, bool)  # within the world's bounds
    end = np.full(S, T)  # control steps within bounds
    nan = np.zeros(S, np.int64)  # planner NaNs up to each world's last step
    ties = [[] for _ in worlds]  # per step: the planner's returns were all tied
    tied_before = np.zeros(S, np.int64)
    for t in range(T):
        running = alive & ~done
        if not np.any(running):
            break
        if hooks:
            seen = [h(w, o) if r else s for h, w, o, r, s in zip(hooks, worlds, obs, running, seen)]
        else:
            seen = obs
        if batched:
            rows = seen + [seen[-1]] * pad
            batch = Observation(jnp.stack([o.qpos for o in rows]), jnp.stack([o.qvel for o in rows]))
            u, state = step_fn(state, batch)
            u = u[:S]
        else:
            u, state = step_fn(state, seen[0])
            u = u[None]
        u = np.where(running[:, None], np.asarray(u, np.float32), 0.0)
        ctrl = np.asarray(to_ctrl(jnp.asarray(u)))
        nan_now = np.asarray(planner_nan_count(state)).reshape(-1)
        nan = np.where(running, np.broadcast_to(nan_now[:S] if nan_now.size > 1 else nan_now, (S,)), nan)
        tied_now = np.broadcast_to(np.asarray(planner_tied_count(state)).reshape(-1)[:S], (S,))
        for i in range(S):
            ties[i].append(bool(running[i] and tied_now[i] > tied_before[i]))
        tied_before = np.array(tied_now)
        for i, w in enumerate(worlds):
            us[i].append(u[i])
            if not running[i]:
                qs[i].append(qs[i][-1])
                continue
            o = w.step(ctrl[i])
            q = np.asarray(w.planar_qpos())
            if getattr(w, "nonfinite", False) or not np.all(np.isfinite(q)):
                alive[i] = False
                qs[i].append(np.full_like(q, np.nan))
                continue
            if getattr(w, "diverged", False):
                alive[i], end[i] = False, t
                qs[i].append(qs[i][-1])
                continue
            obs[i] = o
            qs[i].append(q)
            done[i] = bool(np.linalg.norm(q[oq[0, :2]] - goal[i]) <= tol[i])
    for i in range(S):  # the steps after every world ended
        us[i].extend([np.zeros(4, np.float32)] * (T - len(us[i])))
        qs[i].extend([qs[i][-1]] * (T + 1 - len(qs[i])))
        ties[i].extend([False] * (T - len(ties[i])))
    logs = jax.vmap(summarize, in_axes=(0, 0, 0, 0, None, 0, 0, 0, 0))(
        jnp.asarray(np.array(qs)), jnp.asarray(np.array(us)), jnp.asarray(goal), jnp.asarray(tol),
        oq, jnp.asarray(nan, jnp.int32), jnp.asarray(end, jnp.int32), jnp.asarray(~alive),
        jnp.asarray(np.array(ties)),
    )  # fmt: skip
    return logs if batched else jax.tree_util.tree_map(lambda x: x[0], logs)
