"""Throughput timers of the RMPC look-ahead and planner, C MuJoCo and the NumPy reference.

:func:`measure` gives every measurement of one configuration (K, H, S, S_L) on one
compiled scene; the ``bench`` command (``python -m experiments.bench``) prints and writes them. Every
timing is the median of ``repeats`` calls after a first (compile) call, which is dropped
(:func:`timed`). ``devices`` (more than one) splits the K samples of the look-ahead and
physics-only timings over them (:func:`shard_samples`); the planner step and the C MuJoCo
and reference timings stay on one device.

A control step is S physics steps of the scene's timestep in the world and in the C MuJoCo
and NumPy references, and S_L steps of ``S / S_L`` times that in the look-ahead
(``lookahead_substeps``, :class:`rmpc_jax.planners.base.Spec`). The ratios compare the same
simulated time: the look-ahead's control steps per second against the reference's, which
is its physics steps per second in the reference's steps, ``K H S / t``.
"""

from __future__ import annotations

import copy
import dataclasses
import os
import statistics
import time
from typing import Any, Callable

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from rmpc_jax import reference, rmp
from rmpc_jax.constants import DEFAULT_SEED  # noqa: F401  (the benches' development scene)
from rmpc_jax.mjx_import import mjx
from rmpc_jax.physics.backend import physics_backend
from rmpc_jax.physics.mjx import physics_step
from rmpc_jax.physics.rollout import DEFAULT_SUBSTEPS, LookaheadConfig, cpu_safe_batch, lookahead
from rmpc_jax.planners import make_planner, observe
from rmpc_jax.planners.base import (
    controller,
    lookahead_model,
    make_spec,
    rmp_policy,
    scene_params,
    start_data,
    task,
)
from rmpc_jax.scene import CompiledScene, scene_mjcf
from rmpc_jax.sharding import replicate, shard_leading


def timed(fn: Callable[[], Any], repeats: int) -> tuple[float, float]:
    """``(first_call_s, median_s)`` of ``fn``; the first (compile) call is not in the median."""
    t0 = time.perf_counter()
    jax.block_until_ready(fn())
    first = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
    return first, statistics.median(times)


def cache_size(jitted) -> int:
    """XLA executables held by a jitted function (-1 where this JAX does not say)."""
    size = getattr(jitted, "_cache_size", None)  # private, but the only per-function count
    return int(size()) if callable(size) else -1


def shard_samples(tree, devices):
    """Place a pytree with a leading K axis so that K is split across ``devices``.

    A one-axis mesh (axis ``"k"``, :func:`rmpc_jax.sharding.shard_leading`): a jitted
    ``vmap`` over K whose other inputs are replicated on the same mesh is then partitioned
    by XLA, each device running its share of the rollouts (they are independent). K must be
    a multiple of the device count.
    """
    return shard_leading(tree, devices, "k", "--samples: K")


def _placement(devices):
    """``(shard, replicate)`` for K-sharded timings; identities for one device or None."""
    if devices is None or len(devices) < 2:
        return (lambda x: x), (lambda x: x)
    return (lambda x: shard_samples(x, devices)), (lambda x: replicate(x, devices, "k"))


def lookahead_fn(compiled: CompiledScene, samples: int, horizon: int, substeps: int,
                 variant: tuple[Any, Any] | None = None, batch_size: int | None = None,
                 devices=None, backend: str = "mjx", lookahead_substeps: int | None = None):  # fmt: skip
    """A jitted RMPC look-ahead ``weights (K, W) -> returns (K,)`` and its compile counts.

    Args:
      compiled: the scene; its template fixes the compiled function.
      samples: K (the weights passed in fix it; kept for symmetry with the other timers).
      horizon: H.
      substeps: S.
      variant: ``(mjx.Model, mjx.Data, MjModel)`` to use instead of the compiled scene's
        (levers, :func:`variant_model`).
      batch_size: sequential rollout batches (:class:`rmpc_jax.physics.rollout.LookaheadConfig`).
      devices: more than one: split the K samples over them (:func:`shard_samples`).
      backend: the look-ahead's physics, ``"mjx"``, ``"c"`` or ``"warp"``
        (:func:`rmpc_jax.physics.backend.physics_backend`).
      lookahead_substeps: S_L, the look-ahead's physics steps per control step (None: S).

    Returns:
      ``(run, counts)``: ``run(weights)`` calls the jitted look-ahead; ``counts()`` is
      ``(traces, XLA executables in its cache)``.
    """
    spec = make_spec(compiled, substeps, lookahead_substeps=lookahead_substeps)
    params = scene_params(compiled)
    if variant is not None:
        params = dataclasses.replace(params, model=variant[0], data=variant[1], plan_model=None,
                                     plan_data=None)  # fmt: skip
    count = [0]
    if backend == "mjx":
        mj_model = None
    elif variant is not None:  # the variant's own C model (variant_model)
        mj_model = variant[2]
    else:
        mj_model = compiled.lookahead_mj_model
    physics = physics_backend(backend, mj_model, params.lookahead_model()[0])

    to_ctrl = jax.vmap(jax.vmap(lambda u: controller(spec)(None, None, u)))  # state-free mapping
    config = LookaheadConfig(horizon, spec.lookahead_substeps, batch_size=batch_size,
                             physics=physics)  # fmt: skip

    @jax.jit
    def f(params, obs, weights):
        count[0] += 1  # Python side effect: runs once per trace
        traj = lookahead(
            config, lookahead_model(spec, params), start_data(params, obs),
            rmp_policy(spec, params.arrays), controller(spec), weights, task(spec, params.arrays),
        )  # fmt: skip
        return traj.returns, to_ctrl(traj.actions)  # (K,), (K, H, nu)

    shard, rep = _placement(devices)
    params, obs = rep((params, observe(compiled)))

    def run(w):
        return f(params, obs, shard(w))[0]

    run.physics = physics  # the PhysicsStep, for the record (measure)
    # The controls (K, H, nu) the look-ahead of these weights applied (physics_only_fn replays them).
    run.controls = lambda w: np.asarray(f(params, obs, shard(w))[1])
    return run, (lambda: (count[0], cache_size(f)))


def _warp_keys(physics) -> dict:
    """What the Warp look-ahead was built with: its buffers and the model fields it drives."""
    return {"warp_buffers": dataclasses.asdict(physics.buffers),
            "warp_model_fields": len(physics.fields), "warp_skipped_fields": list(physics.skipped)}  # fmt: skip


def physics_only_fn(compiled: CompiledScene, samples: int, horizon: int, substeps: int,
                    batch_size: int | None = None, devices=None,
                    lookahead_substeps: int | None = None, backend: str = "mjx",
                    ctrl: np.ndarray | None = None):  # fmt: skip
    """Jitted K x (H * S_L) batched physics steps of given controls: no RMPflow, no reward.

    The look-ahead's (maybe pruned) model at its timestep (``lookahead_substeps`` S_L; None: S),
    stepped by the look-ahead's own physics ``backend`` (``"mjx"``: ``mjx.step``; ``"c"``:
    :class:`rmpc_jax.physics.c.CPhysics`, the same host call; ``"warp"``: MuJoCo Warp's
    resident data), from the scene's initial state.

    Args:
      compiled: the scene.
      samples: K.
      horizon: H.
      substeps: S.
      batch_size: sequential batches of the K rollouts (None: all at once).
      devices: more than one: split the K samples over them (:func:`shard_samples`).
      lookahead_substeps: S_L (None: S).
      backend: ``"mjx"``, ``"c"`` or ``"warp"``.
      ctrl: ``(K, H, nu)`` controls, e.g. those a look-ahead applied (``run.controls`` of
        :func:`lookahead_fn`): replaying them steps exactly the look-ahead's physics, contacts
        and solver iterations included. None: one constant control (0.1 on every actuator)
        for all K and H, which barely touches anything (the bench's profile before
        2026-12-24, ``physics_constant_steps_per_s``).
    """
    shard, rep = _placement(devices)
    spec = make_spec(compiled, substeps, lookahead_substeps=lookahead_substeps)
    params = scene_params(compiled)
    m, d0 = rep((lookahead_model(spec, params), params.lookahead_model()[1]))
    substeps = spec.lookahead_substeps
    physics = (physics_step if backend == "mjx" else
               physics_backend(backend, compiled.lookahead_mj_model, params.lookahead_model()[0]))  # fmt: skip

    @jax.jit
    def f(m, d0, ctrl):  # ctrl (K, H, nu)
        def one(c):  # c (H, nu)
            body = lambda d, u: (physics(m, d, u, substeps), None)  # noqa: E731
            return jax.lax.scan(body, d0, c)[0].qpos

        if batch_size is None or batch_size >= samples:
            return jax.vmap(one)(ctrl)
        return jax.lax.map(one, ctrl, batch_size=batch_size)

    if ctrl is None:
        ctrl = np.full((samples, horizon, compiled.mj_model.nu), 0.1, np.float32)
    if np.shape(ctrl) != (samples, horizon, compiled.mj_model.nu):
        raise ValueError(f"ctrl: expected (K, H, nu) = {(samples, horizon, compiled.mj_model.nu)}, "
                         f"got {np.shape(ctrl)}")  # fmt: skip
    ctrl = shard(jnp.asarray(ctrl, jnp.float32))
    return lambda: f(m, d0, ctrl)


def c_replay_steps_per_s(compiled: CompiledScene, ctrl: np.ndarray, substeps: int,
                         lookahead_substeps: int, repeats: int, nthread: int) -> float:  # fmt: skip
    """Steps/s of ``mujoco.rollout.rollout`` replaying a look-ahead's controls on its own model.

    The bare C MuJoCo cost of the look-ahead's physics: the planning model
    (``compiled.lookahead_mj_model``, its solver settings and pairs) at the look-ahead's
    timestep, with the integrator and auto-reset the C look-ahead uses, K rollouts of
    ``H * S_L`` steps, each control ``ctrl (K, H, nu)`` held for S_L steps, from the scene's
    initial state.
    """
    from rmpc_jax.physics.c import drops_coupling

    m = copy.copy(compiled.lookahead_mj_model)
    m.opt.timestep = substeps * float(compiled.mj_model.opt.timestep) / lookahead_substeps
    if drops_coupling(m):  # as CPhysics steps it (rmpc_jax.physics.c, "Integrator")
        m.opt.integrator = int(mujoco.mjtIntegrator.mjINT_IMPLICIT)
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
    d = mujoco.MjData(m)
    d.qpos[:] = compiled.qpos0()
    mujoco.mj_forward(m, d)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state0, spec)
    K = len(ctrl)
    steps = np.repeat(np.asarray(ctrl, np.float64), lookahead_substeps, axis=1)  # (K, H S_L, nu)
    datas = [mujoco.MjData(m) for _ in range(max(nthread, 1))]
    initial = np.tile(state0, (K, 1))
    with mj_rollout.Rollout(nthread=nthread if nthread > 1 else 0) as r:
        run = lambda: r.rollout(m, datas, initial, steps)  # noqa: E731
        _, t = timed(run, repeats)
    return K * steps.shape[1] / t


def c_rollout_steps_per_s(compiled: CompiledScene, samples: int, steps: int, repeats: int,
                          nthread: int, seed: int = 0) -> float:  # fmt: skip
    """Steps/s of ``mujoco.rollout.rollout``: K open-loop rollouts of ``steps`` steps."""
    m = compiled.mj_model
    d = compiled.new_data()
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state0, spec)
    lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
    ctrl = np.random.default_rng(seed).uniform(lo, hi, (samples, steps, m.nu))
    datas = [mujoco.MjData(m) for _ in range(max(nthread, 1))]
    initial = np.tile(state0, (samples, 1))
    with mj_rollout.Rollout(nthread=nthread if nthread > 1 else 0) as r:
        run = lambda: r.rollout(m, datas, initial, ctrl)  # noqa: E731
        _, t = timed(run, repeats)
    return samples * steps / t


def reference_steps_per_s(compiled: CompiledScene, samples: int, horizon: int, substeps: int,
                          repeats: int, seed: int = 0) -> float:  # fmt: skip
    """Steps/s of :func:`experiments.reference.lookahead` on ``samples`` samples."""
    w = np.asarray(rmp.sample_weights(jax.random.PRNGKey(seed), samples, include_default=True))
    q0, v0 = compiled.qpos0(), np.zeros(compiled.mj_model.nv)
    run = lambda: reference.lookahead(compiled, q0, v0, w, horizon, substeps)  # noqa: E731
    _, t = timed(run, repeats)
    return samples * horizon * substeps / t


def variant_model(compiled: CompiledScene, iterations: int | None = None,
                  prune_obstacle_pairs: bool = False):  # fmt: skip
    """``(mjx.Model, mjx.Data, MjModel)`` of the scene with fewer solver iterations or pairs.

    In the compiled scene's MJX implementation (``compiled.impl``; for ``"warp"`` with the
    compiled data's contact buffer).
    """
    if prune_obstacle_pairs:
        spec = mujoco.MjSpec.from_string(scene_mjcf(compiled.scene, visual=False, posed=False))
        # Slot 0 is the target (obj0); keep robot-object and target-obstacle pairs.
        for p in list(spec.pairs):
            if p.geomname1.startswith("obj") and p.geomname1 != "obj0_col":
                spec.delete(p)
        m = spec.compile()
    else:
        m = mujoco.MjModel.from_xml_string(scene_mjcf(compiled.scene, visual=False, posed=False))
    if iterations is not None:
        m.opt.iterations = iterations
    d = mujoco.MjData(m)
    d.qpos[:] = compiled.qpos0()
    mujoco.mj_forward(m, d)
    if compiled.impl != "warp":
        return mjx.put_model(m, impl=compiled.impl), mjx.put_data(m, d, impl=compiled.impl), m
    naconmax = compiled.mjx_data._impl.naconmax  # the compiled scene's buffer (compile_scene)
    return (mjx.put_model(m, impl="warp"), mjx.put_data(m, d, impl="warp", naconmax=naconmax), m)


def solver_label(mj_model) -> str:
    """The solver settings of a planning model in :meth:`rmpc_jax.scene.compile.PlanSolver.parse`'s form."""
    from rmpc_jax.scene.compile import PlanSolver

    o = mj_model.opt
    refsafe = not o.disableflags & int(mujoco.mjtDisableBit.mjDSBL_REFSAFE)
    return PlanSolver(int(o.iterations), int(o.ls_iterations), float(o.tolerance), refsafe).label()


def measure(compiled: CompiledScene, samples: int, horizon: int,
            substeps: int = DEFAULT_SUBSTEPS, repeats: int = 3, reference_samples: int = 4,
            levers: bool = False, seed: int = 0, profile: bool = True,
            batch_size: int | None = None, devices=None, backend: str = "mjx",
            planner_settings: dict | None = None,
            lookahead_substeps: int | None = None) -> dict:  # fmt: skip
    """All measurements of one configuration (K, H, S, S_L) on one compiled scene (a JSON-ready dict).

    ``profile=False`` skips the physics-only timings (its keys are NaN). The profile replays
    the controls ``(K, H, nu)`` that the look-ahead of the bench's weights applied
    (``run.controls``, :func:`lookahead_fn`): ``physics_only_steps_per_s`` steps them in the
    look-ahead's own physics ``backend`` (:func:`physics_only_fn`; the same contacts and
    solver work as the look-ahead), ``lookahead_replayed_s`` times that look-ahead beside
    it, and ``rmp_and_reward_fraction`` is one minus their ratio: the field's, controller's,
    reward's and search's true share. ``c_replay_steps_per_s`` is a bare C MuJoCo rollout of
    the same steps on the planning model (:func:`c_replay_steps_per_s`: the physics' own
    cost at the planning model's solver settings), ``ratio_vs_c_replay`` the look-ahead's
    steps/s over it. ``physics_constant_steps_per_s`` steps one constant control for all K
    and H in the same backend (the profile's meaning before 2026-12-24, when it was MJX's
    for ``backend="c"`` too: it barely touches anything, so it overstated the field's share).
    ``batch_size`` runs the K rollouts of every MJX timing in sequential batches of that size.
    ``devices`` (a list of more than one) shards K of the look-ahead and physics-only timings.
    ``backend`` is the look-ahead's physics (``"mjx"``, ``"c"`` or ``"warp"``), in the
    look-ahead, physics-only and planner timings (and in the levers'). The NumPy reference
    (``reference_steps_per_s``, ``ratio_vs_reference``) is the pusher's only: NaN for
    another robot kind. ``planner_settings`` are
    more ``make_planner(..., "rmpc")`` settings of the planner timing (``plan_hz``), e.g. a
    robot's study settings (``search``, ``iterations``, ``disturbance``); the look-ahead
    timings are of one look-ahead of K either way. ``lookahead_substeps`` is S_L (None: S;
    module docstring): ``lookahead_steps_per_s`` and ``physics_only_steps_per_s`` count the
    look-ahead's own steps, ``K H S_L`` a look-ahead, and the ratios the same simulated time.
    """
    K, H, S = samples, horizon, substeps
    SL = S if lookahead_substeps is None else lookahead_substeps
    B = batch_size
    steps = K * H * SL
    devices = list(devices or jax.devices()[:1])
    weights = rmp.sample_weights(jax.random.PRNGKey(seed), K, include_default=True)

    run, traces = lookahead_fn(compiled, K, H, S, batch_size=B, devices=devices, backend=backend,
                               lookahead_substeps=SL)  # fmt: skip
    keys = iter(jax.random.split(jax.random.PRNGKey(seed + 1), repeats + 1))
    # New weights every call: the same compiled function must serve every call.
    first_la, t_la = timed(lambda: run(rmp.sample_weights(next(keys), K)), repeats)

    # The paper's single draw unless the settings name a search (make_planner's default
    # for the pusher is the study's CEM, three look-aheads per step).
    settings = {"search": "sample", **dict(planner_settings or {})}
    planner = make_planner(compiled, "rmpc", substeps=S, samples=K, horizon=H, batch_size=B,
                           backend=backend, lookahead_substeps=SL, **settings)  # fmt: skip
    plan_traces = [0]

    def counted_step(state, obs):
        plan_traces[0] += 1
        return planner.step(state, obs)

    step = jax.jit(counted_step)
    # Commit the initial state to the device: init()'s uncommitted arrays and step()'s
    # committed outputs are different jit cache keys, so an uncommitted start would compile
    # the planner a second time on the second call (measured: docs/benchmarks.md).
    state0 = jax.device_put(planner.init(jax.random.PRNGKey(seed)), jax.devices()[0])
    box = {"state": state0, "obs": observe(compiled)}

    def plan_once():
        u, box["state"] = step(box["state"], box["obs"])
        return u

    first_plan, t_plan = timed(plan_once, repeats)

    nthread = os.cpu_count() or 1
    t_la_w = t_phys = t_const = c_replay = float("nan")
    if profile:
        # The physics of the look-ahead of `weights`, replayed without field and reward, and
        # that look-ahead itself, side by side (same load); then one constant control.
        ctrl = run.controls(weights)  # (K, H, nu)
        t_phys = timed(physics_only_fn(compiled, K, H, S, B, devices, SL, backend, ctrl), repeats)[1]
        t_la_w = timed(lambda: run(weights), repeats)[1]
        t_const = timed(physics_only_fn(compiled, K, H, S, B, devices, SL, backend), repeats)[1]
        c_replay = c_replay_steps_per_s(compiled, ctrl, S, SL, repeats, nthread)
    c_steps = c_rollout_steps_per_s(compiled, K, H * S, repeats, nthread, seed)
    c_steps_1 = c_rollout_steps_per_s(compiled, K, H * S, repeats, 1, seed)
    # The NumPy reference ports the pusher's field only (rmpc_jax.reference).
    ref_steps = (reference_steps_per_s(compiled, reference_samples, H, S, max(1, repeats // 2),
                                       seed) if compiled.scene.robot.kind == "pusher"
                 else float("nan"))  # fmt: skip
    la_steps = steps / t_la
    la_world_steps = K * H * S / t_la  # the same simulated time in the references' steps
    dev = jax.devices()[0]
    out = {
        "device": dev.device_kind,
        "platform": dev.platform,
        "cores": os.cpu_count(),
        "devices": len(devices),
        "jax": jax.__version__,
        "mujoco": mujoco.__version__,
        "template": [compiled.template[0], list(compiled.template[1])],
        "robot": compiled.scene.robot.kind,
        "planner": {"search": "sample", **settings},
        "pruned_obstacle_pairs": compiled.plan_mj_model is not None
        and compiled.plan_mj_model.npair < compiled.mj_model.npair,
        "plan_solver": solver_label(compiled.lookahead_mj_model),
        "backend": backend,
        "impl": compiled.impl,
        **(_warp_keys(run.physics) if backend == "warp" else {}),
        "table_friction": compiled.table_friction,
        "K": K,
        "H": H,
        "substeps": S,
        "lookahead_substeps": SL,
        "lookahead_timestep": S * float(compiled.mj_model.opt.timestep) / SL,
        "batch_size": B,
        "repeats": repeats,
        "compile_s": round(first_la - t_la, 2),
        "compilations": traces()[0],
        "xla_compilations": traces()[1],
        "plan_compile_s": round(first_plan - t_plan, 2),
        "plan_compilations": plan_traces[0],
        "plan_xla_compilations": cache_size(step),
        "lookahead_s": t_la,
        "lookahead_steps_per_s": la_steps,
        "plan_s": t_plan,
        "plan_hz": 1.0 / t_plan,
        "lookahead_replayed_s": t_la_w,
        "physics_only_steps_per_s": steps / t_phys,
        "physics_only_backend": backend,
        "physics_constant_steps_per_s": steps / t_const,
        "rmp_and_reward_fraction": max(0.0, 1.0 - t_phys / t_la_w),
        "c_replay_steps_per_s": c_replay,
        "ratio_vs_c_replay": steps / t_la_w / c_replay,
        "c_rollout_steps_per_s": c_steps,
        "c_rollout_nthread": nthread,
        "c_rollout_1thread_steps_per_s": c_steps_1,
        "reference_steps_per_s": ref_steps,
        "reference_samples": reference_samples,
        "ratio_vs_c_rollout": la_world_steps / c_steps,
        "ratio_vs_reference": la_world_steps / ref_steps,
    }
    if levers:
        for name, kw in {
            "iterations_4": {"iterations": 4},
            "no_obstacle_pairs": {"prune_obstacle_pairs": True},
        }.items():
            run_v, _ = lookahead_fn(compiled, K, H, S, variant=variant_model(compiled, **kw),
                                    batch_size=B, devices=devices, backend=backend,
                                    lookahead_substeps=SL)  # fmt: skip
            _, t_v = timed(lambda: run_v(weights), repeats)  # noqa: B023
            _, t_base = timed(lambda: run(weights), repeats)  # side by side, same load
            out[f"lever_{name}_speedup"] = t_base / t_v
            out[f"lever_{name}_steps_per_s"] = steps / t_v
        out["lever_backend"], out["lever_impl"] = backend, compiled.impl
    return out


def parse_batch_size(arg: str, K: int, compiled: CompiledScene | None) -> int | None:
    """The rollout batch size of ``--batch-size`` for K samples: None means all K in one batch.

    Args:
      arg: ``"auto"`` (on CPU the largest batch that jaxlib 0.10 factorizes inline, else
        all K), ``"none"`` (all K) or a positive integer.
      K: samples.
      compiled: the scene (``"auto"`` reads its ``nv``).

    Raises:
      ValueError: ``arg`` is none of those.
    """
    if arg == "none":
        return None
    if arg == "auto":
        if jax.devices()[0].platform != "cpu":
            return None
        b = cpu_safe_batch(compiled.mj_model.nv)
        return b if b < K else None
    try:
        b = int(arg)
    except ValueError:
        raise ValueError(f"--batch-size: expected auto, none or a positive integer, got {arg!r}") from None
    if b < 1:
        raise ValueError(f"--batch-size: must be >= 1, got {b}")
    return b if b < K else None
