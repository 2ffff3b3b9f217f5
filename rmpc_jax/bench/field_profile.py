"""What the RMPflow field costs inside the look-ahead, piece by piece (``experiments.field_profile``).

:func:`field_setup` builds the bench's scene, K look-ahead states and the pieces: the field
as the look-ahead calls it, its parts, the reward, one ``mjx.step`` and one control step,
each a function of one sample's ``(qpos, qvel, weights)`` vmapped over K. :func:`profile`
counts one piece's optimized XLA program (:func:`cost`, :func:`hlo_counts`) and times it;
:func:`lookahead_profile` times the field-driven look-ahead against the open-loop replay of
its actions, so that the field's share of the look-ahead's time shows.
"""

from __future__ import annotations

import dataclasses
import re
import statistics
import time
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from rmpc_jax import rmp
from rmpc_jax.bench.throughput import DEFAULT_SEED, physics_only_fn
from rmpc_jax.physics.mjx import mjx_step, physics_step
from rmpc_jax.physics.rollout import (
    DEFAULT_SUBSTEPS,
    LookaheadConfig,
    lookahead,
    object_poses,
    reward,
)
from rmpc_jax.planners import observe
from rmpc_jax.planners.base import (
    SceneParams,
    Spec,
    controller,
    make_spec,
    rmp_inputs,
    rmp_policy,
    scene_params,
    start_data,
    task,
)
from rmpc_jax.scene import CompiledScene, compile_scene, random_scene

_SKIP = {"parameter", "constant", "get-tuple-element", "tuple", "bitcast"}
_OP = re.compile(r"=\s.*?\b([a-z][a-z0-9\-]*)\(")
_CALLEE = re.compile(
    r"\b(body|condition|to_apply|true_computation|false_computation|calls)=%?([\w.\-]+)"
)
_BRANCHES = re.compile(r"branch_computations=\{([^}]*)\}")
_TRIP = re.compile(r'"known_trip_count":\{"n":"(\d+)"\}')


def hlo_counts(text: str) -> dict:
    """Counts of an optimized HLO module's text (``compiled.as_text()``).

    Returns:
      ``ops`` (executed instructions, no parameters/constants/tuples/bitcasts), ``fusions``,
      ``loop_ops`` (of them, inside while loops), ``ops_per_call`` (loop instructions counted
      once per known trip) and ``instructions`` (every instruction of every computation).
    """
    comps, entry, name = {}, None, None
    for line in text.splitlines():
        if not line.startswith(" ") and line.rstrip().endswith("{"):
            head = line.split("(")[0].split()
            name = head[-1].lstrip("%")
            if head[0] == "ENTRY":
                entry = name
            comps[name] = []
        elif line.strip() == "}":
            name = None
        elif name is not None and "=" in line:
            comps[name].append(line)
    counts = dict(ops=0, fusions=0, loop_ops=0, ops_per_call=0)

    def walk(comp, mult, in_loop, seen):
        for line in comps.get(comp, []):
            m = _OP.search(line)
            op = m.group(1) if m else "?"
            if op not in _SKIP:
                counts["ops"] += 1
                counts["fusions"] += op == "fusion"
                counts["loop_ops"] += in_loop
                counts["ops_per_call"] += mult
            callees = [(k, c) for k, c in _CALLEE.findall(line)]
            for group in _BRANCHES.findall(line):
                callees += [("branch", c.strip().lstrip("%")) for c in group.split(",")]
            if op == "while":
                trip = _TRIP.search(line)
                n = int(trip.group(1)) if trip else 1
                for k, c in callees:
                    if k in ("body", "condition") and c not in seen:
                        walk(c, mult * n, True, seen | {c})
            elif op in ("call", "conditional"):
                for _, c in callees:
                    if c not in seen:
                        walk(c, mult, in_loop, seen | {c})

    walk(entry, 1, False, {entry})
    counts["instructions"] = sum(len(v) for v in comps.values())
    return counts


def cost(compiled) -> dict:
    """``flops`` and ``bytes`` of ``compiled.cost_analysis()`` (NaN where not reported)."""
    ca = compiled.cost_analysis()
    if isinstance(ca, (list, tuple)):
        ca = ca[0] if ca else {}
    ca = ca or {}
    return {"flops": float(ca.get("flops", float("nan"))),
            "bytes": float(ca.get("bytes accessed", float("nan")))}  # fmt: skip


def profile(fn, args, repeats: int) -> dict:
    """Counts and median time of ``jax.jit(fn)`` on ``args``."""
    jitted = jax.jit(fn)
    compiled = jitted.lower(*args).compile()
    row = {**cost(compiled), **hlo_counts(compiled.as_text())}
    if repeats > 0:
        jax.block_until_ready(compiled(*args))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        times.append(time.perf_counter() - t0)
    row["ms"] = 1e3 * statistics.median(times) if times else float("nan")
    row["min_ms"] = 1e3 * min(times) if times else float("nan")
    return row


def optimized_hlo(fn, args) -> str:
    """The optimized HLO text of ``jax.jit(fn)`` on ``args``."""
    return jax.jit(fn).lower(*args).compile().as_text()


def pieces(spec, arrays):
    """``{name: fn(qpos (nq,), qvel (nv,), weights (W,)) -> pytree}``, one sample each."""
    policy = rmp_policy(spec, arrays)

    def setup(q, v, w):
        robot, scene = rmp_inputs(spec, arrays, q, v)
        pose_r, shape_r = rmp.robot_footprint(robot)
        return robot, scene, pose_r, shape_r, rmp.unpack(w)

    def field(q, v, w):
        return policy(q, v, jnp.zeros((), jnp.int32), w)

    def accel(q, v, w):
        robot, scene = rmp_inputs(spec, arrays, q, v)
        return rmp.rmp_accel(robot, scene, w)

    def geometry(q, v, w):
        robot, scene, pose_r, shape_r, ww = setup(q, v, w)
        return tuple(rmp.push_geometry(robot, scene, pose_r, shape_r, ww))

    def detour(q, v, w):
        robot, scene, pose_r, shape_r, ww = setup(q, v, w)
        u0 = rmp.push_frame(scene)
        sweep = rmp.support_distance(rmp.frame_axes(0.0)[1], scene.target_shape, 0.0)
        return rmp.detour(scene, sweep + 0.0 * u0[0], ww["detour_margin"], ww["detour_gain"],
                          ww["detour_side"], clip=not robot.faces, u0=u0)  # fmt: skip

    def snap(q, v, w):
        robot, scene, pose_r, shape_r, ww = setup(q, v, w)
        u = rmp.push_frame(scene)
        return rmp.snap_direction(u, pose_r[2], ww["push_max"],
                                  facing=scene.target_pose[:2] - robot.pos, turn=ww["detour_side"])  # fmt: skip

    def target_jet(q, v, w):
        robot, scene, pose_r, shape_r, ww = setup(q, v, w)
        return rmp.pair_jet(pose_r, robot.vel, shape_r, scene.target_pose, scene.target_shape)

    def obstacles(q, v, w):
        robot, scene, pose_r, shape_r, ww = setup(q, v, w)
        return rmp.obstacle_group(pose_r, shape_r, robot.vel, scene.obstacle_pose,
                                  scene.obstacle_shape, ww["obstacle_margin"],
                                  ww["obstacle_scale"], ww)  # fmt: skip

    def carried(q, v, w):
        robot, scene, pose_r, shape_r, ww = setup(q, v, w)
        return rmp.obstacle_group(scene.target_pose, scene.target_shape, robot.vel,
                                  scene.obstacle_pose, scene.obstacle_shape,
                                  ww["carried_margin"], ww["carried_scale"], ww)  # fmt: skip

    def solve(q, v, w):
        # The field's pullback and solve, on stand-in leaves of its groups' shapes: four 2-D
        # leaves, and 1-D groups of 2 (orbit, target), M (obstacles) and M (carried) leaves.
        m = arrays.shapes.shape[0] - 1
        g2 = [rmp.leaf_2d(v[:2] * w[i], jnp.eye(2) * w[i + 1]) for i in range(4)]
        g1 = []
        for n in (2, m, m):
            x = q[0] + jnp.arange(n, dtype=q.dtype)
            g1.append(rmp.leaves_1d(v[None, :2] + x[:, None], w[6] * x, w[7] * x, w[8] * x))
        return rmp.solve_metric(*rmp.sum_pullbacks(g2 + g1))

    return dict(field=field, rmp_accel=accel, push_geometry=geometry, detour=detour,
                snap_direction=snap, target_jet=target_jet, obstacle_group=obstacles,
                carried_group=carried, solve=solve)  # fmt: skip


@dataclasses.dataclass(frozen=True)
class FieldSetup:
    """The profiled scene, its K look-ahead states and every piece (:func:`field_setup`).

    Attributes:
      compiled: the bench's scene.
      spec: its planner spec (``substeps`` S).
      params: its scene params.
      scene_seed: the scene's seed.
      num_objects: N, as asked of :func:`rmpc_jax.scene.random_scene`.
      qpos: (K, nq) states: the scene's initial state with the robot moved at random.
      qvel: (K, nv) their velocities: the robot set moving at random.
      weights: (K, W) weight vectors (:func:`rmpc_jax.rmp.sample_weights`, the default first).
      fns: ``{name: fn(qpos (K, nq), qvel (K, nv), weights (K, W))}``: :func:`pieces`
        vmapped, ``reward``, ``mjx_step`` and ``control_step``.
    """

    compiled: CompiledScene
    spec: Spec
    params: SceneParams
    scene_seed: int
    num_objects: int
    qpos: jax.Array
    qvel: jax.Array
    weights: jax.Array
    fns: dict[str, Callable]

    @property
    def inputs(self) -> tuple[jax.Array, jax.Array, jax.Array]:
        """``(qpos, qvel, weights)``, the arguments of every piece."""
        return self.qpos, self.qvel, self.weights

    def header(self) -> dict:
        """The device, the JAX version and the sizes: the first row the command prints."""
        dev = jax.devices()[0]
        return {"device": dev.device_kind, "platform": dev.platform, "jax": jax.__version__,
                "K": self.qpos.shape[0], "N": self.num_objects, "scene_seed": self.scene_seed,
                "substeps": self.spec.substeps}  # fmt: skip


def field_setup(samples: int, num_objects: int, scene_seed: int | None = None, seed: int = 0,
                substeps: int | None = None) -> FieldSetup:  # fmt: skip
    """The bench's scene and K states of its look-ahead, with every piece to profile.

    Args:
      samples: K.
      num_objects: N of :func:`rmpc_jax.scene.random_scene`.
      scene_seed: the scene's seed (None: the bench's, :data:`rmpc_jax.bench.throughput.DEFAULT_SEED`).
      seed: seed of the K states and weights.
      substeps: S (None: the look-ahead's default).
    """
    scene_seed = DEFAULT_SEED if scene_seed is None else scene_seed
    substeps = DEFAULT_SUBSTEPS if substeps is None else substeps
    compiled = compile_scene(random_scene(scene_seed, num_objects=num_objects))
    spec = make_spec(compiled, substeps)
    params = scene_params(compiled)
    model, data = params.lookahead_model()
    K = samples
    k1, k2, k3 = jax.random.split(jax.random.PRNGKey(seed), 3)
    rq = spec.rq()
    qpos = jnp.tile(data.qpos[None], (K, 1))
    qpos = qpos.at[:, rq[:2]].add(jax.random.uniform(k1, (K, 2), minval=-0.3, maxval=0.3))
    qvel = jnp.tile(data.qvel[None], (K, 1))
    qvel = qvel.at[:, rq[:2]].set(jax.random.uniform(k2, (K, 2), minval=-0.3, maxval=0.3))
    weights = rmp.sample_weights(k3, K, include_default=True)

    fns = {name: jax.vmap(f) for name, f in pieces(spec, params.arrays).items()}
    tk = task(spec, params.arrays)

    def rew(q, v, w):
        prev = object_poses(data.qpos, tk.object_qpos)
        return reward(prev, object_poses(q, tk.object_qpos), tk.goal, tk.radii)

    fns["reward"] = jax.vmap(rew)
    ctrl = jnp.zeros((K, compiled.mj_model.nu), jnp.float32)
    fns["mjx_step"] = lambda q, v, w: jax.vmap(
        lambda q, v, c: mjx_step(model, data.replace(qpos=q, qvel=v, ctrl=c)).qpos)(q, v, ctrl)  # fmt: skip
    fns["control_step"] = lambda q, v, w: jax.vmap(
        lambda q, v, c: physics_step(model, data.replace(qpos=q, qvel=v), c, substeps).qpos)(
        q, v, ctrl)  # fmt: skip
    return FieldSetup(compiled, spec, params, scene_seed, num_objects, qpos, qvel, weights, fns)


def lookahead_profile(compiled, spec, params, K, H, weights, repeats, batch_size) -> dict:
    """Times of the field-driven look-ahead and of the open-loop replay of its actions."""
    obs = observe(compiled)
    model = params.lookahead_model()[0]
    data = start_data(params, obs)
    tk = task(spec, params.arrays)
    config = LookaheadConfig(H, spec.substeps, batch_size=batch_size)

    def closed(weights):
        traj = lookahead(config, model, data, rmp_policy(spec, params.arrays), controller(spec),
                         weights, tk)  # fmt: skip
        return traj.returns, traj.actions

    def replay(actions):
        policy = lambda q, v, t, seq: seq[t]  # noqa: E731
        traj = lookahead(config, model, data, policy, controller(spec), actions, tk)
        return traj.returns, traj.actions

    row = {"piece": "lookahead", "H": H, "batch_size": batch_size}
    c_closed = jax.jit(closed).lower(weights).compile()
    ret, actions = jax.block_until_ready(c_closed(weights))
    c_replay = jax.jit(replay).lower(actions).compile()
    ret2, _ = jax.block_until_ready(c_replay(actions))
    row["lookahead_counts"] = {**cost(c_closed), **hlo_counts(c_closed.as_text())}
    row["replay_counts"] = {**cost(c_replay), **hlo_counts(c_replay.as_text())}
    row["replay_max_return_diff"] = float(np.nanmax(np.abs(np.asarray(ret) - np.asarray(ret2))))
    t_c, t_r = [], []
    for _ in range(repeats):  # interleaved, so both see the same load
        t0 = time.perf_counter()
        jax.block_until_ready(c_closed(weights))
        t_c.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        jax.block_until_ready(c_replay(actions))
        t_r.append(time.perf_counter() - t0)
    # The bench's physics-only profile: a constant control, the same for every rollout.
    phys = physics_only_fn(compiled, K, H, spec.substeps, batch_size)
    jax.block_until_ready(phys())
    t_p = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(phys())
        t_p.append(time.perf_counter() - t0)
    row["physics_only_ms"] = 1e3 * statistics.median(t_p)
    row["lookahead_ms"] = 1e3 * statistics.median(t_c)
    row["replay_ms"] = 1e3 * statistics.median(t_r)
    row["field_fraction"] = 1.0 - row["replay_ms"] / row["lookahead_ms"]
    # The fastest calls: on a loaded machine the least disturbed by other work.
    row["lookahead_min_ms"], row["replay_min_ms"] = 1e3 * min(t_c), 1e3 * min(t_r)
    row["field_fraction_min"] = 1.0 - min(t_r) / min(t_c)
    row["bench_fraction"] = 1.0 - row["physics_only_ms"] / row["lookahead_ms"]
    row["lookahead_steps_per_s"] = K * H * spec.substeps / statistics.median(t_c)
    return row
