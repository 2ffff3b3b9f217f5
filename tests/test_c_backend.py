"""The C MuJoCo look-ahead backend against the MJX look-ahead, and its planner contract."""

import copy

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from backend_cases import (
    MJX_TOLERANCE,
    H,
    K,
    assert_push_returns_match,
    at,
    behind_target,
    lookahead_of,
    scene_pair,
    small_scene,
)
from jit_check import assert_step_compiles_once

from rmpc_jax import rmp
from rmpc_jax.physics import rollout
from rmpc_jax.physics.c import CPhysics
from rmpc_jax.physics.mjx import physics_step
from rmpc_jax.planners import Observation, make_planner, observe, scene_params
from rmpc_jax.planners.base import (
    controller,
    lookahead_model,
    make_spec,
    rmp_policy,
    start_data,
    task,
)
from rmpc_jax.scene import compile_scene

# Planning-solver settings whose look-ahead returns stay within MJX_TOLERANCE of the full
# settings' on both test pushes (test_plan_solver_returns_against_full_settings).
SETTINGS_WITHIN = ("6,10,1e-4",)
# m, rad: the backend against mj_step on the scene's own MjModel; the backend rounds the
# state to float32 between control steps (measured 1.2e-8 over H = 5 with contact).
_C_TOLERANCE = 1e-6
# m, rad: float32 MJX against float64 C without contact (measured 9e-8 over H = 5).
_FREE_TOLERANCE = 1e-6


scenes = pytest.fixture(scope="module")(scene_pair)  # two scenes of one template


@pytest.fixture(scope="module")
def lookaheads(scenes):
    """Jitted RMPC look-aheads ``(params, obs) -> Trajectory`` for both backends."""
    c = lookahead_of(scenes[0], CPhysics(scenes[0].mj_model), lambda p: p.lookahead_model()[0])
    mjx = lookahead_of(scenes[0], physics_step, lambda p: p.lookahead_model()[0])
    return {"mjx": jax.jit(mjx), "c": jax.jit(c), "c_raw": c}


def c_mujoco_replay(compiled, obs: Observation, traj: rollout.Trajectory):
    """``mj_step`` on the scene's own MjModel, replaying the look-ahead's actions (float64).

    Returns ``(robot (K, H, nr), objects (K, H, N, 3))``.
    """
    spec, m = make_spec(compiled), compiled.mj_model
    ctrl = np.asarray(jax.vmap(jax.vmap(lambda u: controller(spec)(None, None, u)))(traj.actions))
    d = mujoco.MjData(m)
    robot, objects = [], []
    for k in range(K):
        d.qpos[:], d.qvel[:], d.qacc_warmstart[:] = obs.qpos, obs.qvel, 0.0
        for t in range(H):
            d.ctrl[:] = ctrl[k, t]
            mujoco.mj_step(m, d, nstep=spec.substeps)
            robot.append(d.qpos[compiled.robot_qpos].copy())
            objects.append(d.qpos[compiled.object_qpos].copy())
    n = compiled.num_objects
    return np.reshape(robot, (K, H, -1)), np.reshape(objects, (K, H, n, 3))


@pytest.mark.parametrize("scene", [0, 1])
def test_free_motion_matches_mjx(scene, scenes, lookaheads):
    c = scenes[scene]
    obs = at(c, (-0.3, 0.3))
    a = lookaheads["mjx"](scene_params(c), obs)
    b = lookaheads["c"](scene_params(c), obs)
    for name in ("robot", "objects", "returns"):
        np.testing.assert_allclose(np.asarray(getattr(b, name)), np.asarray(getattr(a, name)),
                                   atol=_FREE_TOLERANCE, rtol=0, err_msg=name)  # fmt: skip
    moved = np.linalg.norm(np.asarray(b.robot[:, -1, :2]) - np.array([-0.3, 0.3]), axis=-1)
    assert moved.max() > 0.02  # the robot moves, and touches nothing
    np.testing.assert_array_equal(np.asarray(b.returns), 0.0)


@pytest.mark.parametrize("scene", [0, 1])
def test_push_matches_c_mujoco(scene, scenes, lookaheads):
    """Scene 1 runs on scene 0's C model with scene 1's traced values applied."""
    c = scenes[scene]
    obs = at(c, behind_target(c))
    traj = lookaheads["c"](scene_params(c), obs)
    robot, objects = c_mujoco_replay(c, obs, traj)
    np.testing.assert_allclose(np.asarray(traj.robot), robot, atol=_C_TOLERANCE, rtol=0)
    np.testing.assert_allclose(np.asarray(traj.objects), objects, atol=_C_TOLERANCE, rtol=0)
    pushed = objects[:, -1, 0, 0] - float(obs.qpos[c.object_qpos[0, 0]])
    assert pushed.max() > 0.01  # the target is pushed >= 1 cm along +x


@pytest.mark.parametrize("scene", [0, 1])
def test_push_returns_match_mjx(scene, scenes, lookaheads):
    assert_push_returns_match(lookaheads, "c", scenes[scene])


def test_vmap_over_scenes_matches_each_scene(scenes, lookaheads):
    """One host call steps both scenes' K samples, each on its own model."""
    params = [scene_params(c) for c in scenes]
    flat = [jax.tree_util.tree_flatten(p)[0] for p in params]
    stacked = jax.tree_util.tree_unflatten(
        jax.tree_util.tree_structure(params[0]), [jnp.stack(x) for x in zip(*flat)]
    )
    obs = [at(c, behind_target(c)) for c in scenes]
    obs_s = Observation(jnp.stack([o.qpos for o in obs]), jnp.stack([o.qvel for o in obs]))
    both = jax.jit(jax.vmap(lookaheads["c_raw"]))(stacked, obs_s)
    for i, c in enumerate(scenes):
        one = lookaheads["c"](scene_params(c), obs[i])
        np.testing.assert_allclose(np.asarray(both.returns[i]), np.asarray(one.returns), atol=1e-6)


def test_unstable_rollouts_score_minus_inf(scenes, lookaheads):
    c = scenes[0]
    obs = observe(c)
    obs = Observation(obs.qpos, obs.qvel.at[0].set(1e12))
    traj = lookaheads["c"](scene_params(c), obs)
    assert np.all(np.asarray(traj.nan))
    assert np.all(np.asarray(traj.returns) == -np.inf)


def test_non_finite_actions_score_minus_inf(scenes):
    """C MuJoCo zeroes a non-finite ctrl and steps on; the look-ahead still flags the rollout.

    Without the action in the look-ahead's check, the NaN-weight rollout scored 0 here (the
    box standing still), above any rollout that disturbs an obstacle, with a NaN first action.
    """
    c = scenes[0]
    spec, params = make_spec(c), scene_params(c)
    w = rmp.sample_weights(jax.random.PRNGKey(1), 3, include_default=True)
    w = jnp.concatenate([w, jnp.full((1, w.shape[1]), jnp.nan)])  # the last gives NaN actions
    physics = CPhysics(c.mj_model)
    traj = jax.jit(lambda obs: rollout.lookahead(
        rollout.LookaheadConfig(H, spec.substeps, physics=physics), params.lookahead_model()[0],
        start_data(params, obs), rmp_policy(spec, params.arrays), controller(spec), w,
        task(spec, params.arrays),
    ))(at(c, behind_target(c)))  # fmt: skip
    assert np.all(~np.isfinite(np.asarray(traj.first_action[3])))
    assert np.asarray(traj.nan).tolist() == [False, False, False, True]
    assert float(traj.returns[3]) == -np.inf and np.all(np.isfinite(np.asarray(traj.returns[:3])))


@pytest.mark.parametrize("method", ["rmpc", "mpc"])
def test_planner_step_jits_once(method, scenes):
    """``backend="c"``: one trace and one executable across steps and scenes of a template."""
    c0, c1 = scenes
    search = {"search": "sample"} if method == "rmpc" else {}
    planner = make_planner(c0, method, samples=4, horizon=3, backend="c", mj_model=c0.mj_model,
                           **search)  # fmt: skip
    assert_step_compiles_once(planner, (c0, c1))


def test_backend_errors(scenes):
    c = scenes[0]
    with pytest.raises(ValueError, match="backend: unknown 'cuda'"):
        make_planner(c, "rmpc", backend="cuda")
    with pytest.raises(ValueError, match="mj_model: only for backend='c'"):
        make_planner(c, "rmpc", mj_model=c.mj_model)
    pruned = compile_scene(small_scene(obstacles=((0.25, 0.05), (0.2, -0.3))),
                           prune_obstacle_pairs=True)  # fmt: skip
    with pytest.raises(ValueError, match="mj_model: .*npair"):
        make_planner(pruned, "rmpc", backend="c", mj_model=pruned.mj_model)
    # Without mj_model, make_planner takes the look-ahead's own C model (here the pruned one).
    assert pruned.lookahead_mj_model is pruned.plan_mj_model
    assert pruned.plan_mj_model.npair < pruned.mj_model.npair
    make_planner(pruned, "rmpc", backend="c")
    make_planner(c, "mpc", backend="c")


def test_long_horizon_cem_step(scenes):
    """H = 40, the detour's horizon: a CEM step on the C backend keeps every rollout finite."""
    c = scenes[0]
    planner = make_planner(c, "rmpc", samples=K, horizon=40, backend="c", search="cem",
                           iterations=2, elites=2)  # fmt: skip
    state = planner.init(jax.random.PRNGKey(0), scene_params(c))
    u, state = jax.jit(planner.step)(state, at(c, behind_target(c)))
    assert np.all(np.isfinite(np.asarray(u)))
    assert int(state.nan_count) == 0
    assert float(state.best_return) > 0.05  # pushed >= 5 cm toward the goal within 4 s


def test_eager_and_vmapped_calls_match_the_jitted_one(scenes):
    """Outside ``jit`` the host call runs as it stands, and under ``vmap`` too (eagerly)."""
    c = scenes[0]
    params = scene_params(c)
    model = params.lookahead_model()[0]
    data = start_data(params, at(c, behind_target(c)))
    physics = CPhysics(c.mj_model)
    ctrl = jnp.stack([jnp.full((c.mj_model.nu,), 0.2), jnp.full((c.mj_model.nu,), -0.2)])
    jitted = jax.jit(lambda u: physics(model, data, u, 3).qpos)(ctrl[0])
    eager = physics(model, data, ctrl[0], 3).qpos
    both = jax.vmap(lambda u: physics(model, data, u, 3).qpos)(ctrl)
    np.testing.assert_array_equal(np.asarray(eager), np.asarray(jitted))
    np.testing.assert_array_equal(np.asarray(both[0]), np.asarray(jitted))
    assert float(jnp.max(jnp.abs(both[1] - both[0]))) > 1e-3  # the two controls move it apart


def test_a_longer_lookahead_timestep_reaches_both_engines(scenes):
    """``lookahead_substeps=3``: 3 steps of 1/30 s a control step, in C and in MJX.

    The C push replays as ``mj_step`` on a copy of the MjModel with that timestep, so the
    traced timestep reached the C model; MJX's free motion is C's to 1e-6 m, which three
    steps of 0.02 s (0.06 s of motion a control step, not 0.1 s) would miss by centimetres. In contact the two
    engines part more than at 0.02 s: measured 3.5e-3 m of return in one of these 6 pushes,
    against 4.4e-4 (``test_push_returns_match_mjx``), which is reported, not tested.
    """
    c = scenes[1]  # scene 1 runs on scene 0's C model with its own values
    spec = make_spec(c, lookahead_substeps=3)
    params = scene_params(c)
    w = rmp.sample_weights(jax.random.PRNGKey(1), K, include_default=True)

    def build(physics):
        return jax.jit(lambda p, obs: rollout.lookahead(
            rollout.LookaheadConfig(H, spec.lookahead_substeps, physics=physics),
            lookahead_model(spec, p), start_data(p, obs), rmp_policy(spec, p.arrays),
            controller(spec), w, task(spec, p.arrays),
        ))  # fmt: skip

    obs = at(c, behind_target(c))
    traj = build(CPhysics(scenes[0].mj_model))(params, obs)
    m = copy.copy(c.mj_model)
    m.opt.timestep = 0.1 / 3
    ctrl = np.asarray(jax.vmap(jax.vmap(lambda u: controller(spec)(None, None, u)))(traj.actions))
    d = mujoco.MjData(m)
    for k in range(K):
        d.qpos[:], d.qvel[:], d.qacc_warmstart[:] = obs.qpos, obs.qvel, 0.0
        for t in range(H):
            d.ctrl[:] = ctrl[k, t]
            mujoco.mj_step(m, d, nstep=3)
            np.testing.assert_allclose(np.asarray(traj.objects[k, t]), d.qpos[c.object_qpos],
                                       atol=_C_TOLERANCE, rtol=0)  # fmt: skip
    pushed = np.asarray(traj.objects[:, -1, 0, 0]) - float(obs.qpos[c.object_qpos[0, 0]])
    assert pushed.max() > 0.01
    free = at(c, (-0.3, 0.3))
    a, b = build(physics_step)(params, free), build(CPhysics(scenes[0].mj_model))(params, free)
    np.testing.assert_allclose(np.asarray(a.robot), np.asarray(b.robot), atol=_FREE_TOLERANCE, rtol=0)
    moved = np.linalg.norm(np.asarray(b.robot[:, -1, :2]) - np.array([-0.3, 0.3]), axis=-1)
    assert moved.max() > 0.02


def test_the_c_batch_takes_its_threads_from_omp_num_threads(scenes, monkeypatch):
    """0 threads: OMP_NUM_THREADS where set (a Ray task sets its CPUs there), else one per core."""
    m = scenes[0].mj_model
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    assert CPhysics(m).nthread == 1 and CPhysics(m, 3).nthread == 3
    for unset in ("", "many", "-2"):
        monkeypatch.setenv("OMP_NUM_THREADS", unset)
        assert CPhysics(m).nthread == 0, unset  # mujoco's own: one per core
    monkeypatch.delenv("OMP_NUM_THREADS")
    assert CPhysics(m).nthread == 0


def _replay_objects(m, compiled, obs, ctrl, substeps):
    """``mj_step`` on ``m`` replaying ``ctrl (K, H, nu)`` from ``obs``: objects (K, H, N, 3)."""
    d, out = mujoco.MjData(m), []
    for k in range(len(ctrl)):
        d.qpos[:], d.qvel[:], d.qacc_warmstart[:] = obs.qpos, obs.qvel, 0.0
        for t in range(ctrl.shape[1]):
            d.ctrl[:] = ctrl[k, t]
            mujoco.mj_step(m, d, nstep=substeps)
            out.append(d.qpos[compiled.object_qpos].copy())
    return np.reshape(out, (len(ctrl), ctrl.shape[1], compiled.num_objects, 3))


def test_plan_solver_reaches_both_engines():
    """``compile_scene(plan_solver=...)``: the same settings in the MJX model and the C model.

    MJX reads ``iterations`` and ``ls_iterations`` as static fields of the look-ahead model
    and ``tolerance`` as a traced one; the C look-ahead steps ``lookahead_mj_model``'s copy
    with the traced values. The C push (S_L = 3, refsafe off) replays as ``mj_step`` on a
    copy of the world's MjModel given those options by hand, to 1e-6 m; with refsafe on (as
    built) the same controls end more than 1e-4 m elsewhere, so the flag reached the C step.
    A C model of other settings is refused by name.
    """
    from rmpc_jax.physics.backend import physics_backend
    from rmpc_jax.scene.compile import PlanSolver

    ps = PlanSolver(3, 5, 1e-6, refsafe=False)
    c = compile_scene(small_scene(), plan_solver=ps)
    spec, params = make_spec(c, lookahead_substeps=3), scene_params(c)
    model = lookahead_model(spec, params)
    refsafe = int(mujoco.mjtDisableBit.mjDSBL_REFSAFE)
    assert (model.opt.iterations, model.opt.ls_iterations) == (3, 5) and model.opt.disableflags & refsafe
    assert float(model.opt.tolerance) == pytest.approx(1e-6)
    physics = physics_backend("c", c.lookahead_mj_model, model)
    w = rmp.sample_weights(jax.random.PRNGKey(1), K, include_default=True)
    f = jax.jit(lambda p, obs: rollout.lookahead(
        rollout.LookaheadConfig(H, spec.lookahead_substeps, physics=physics),
        lookahead_model(spec, p), start_data(p, obs), rmp_policy(spec, p.arrays), controller(spec),
        w, task(spec, p.arrays)))  # fmt: skip
    obs = at(c, behind_target(c))
    traj = f(params, obs)
    stepped = list(physics._models.values())  # the C models the host call stepped
    assert stepped and all((m.opt.iterations, m.opt.ls_iterations, m.opt.tolerance) == (3, 5, 1e-6)
                           and m.opt.disableflags & refsafe for m in stepped)  # fmt: skip
    ctrl = np.asarray(jax.vmap(jax.vmap(lambda u: controller(spec)(None, None, u)))(traj.actions))
    by_hand = copy.copy(c.mj_model)
    by_hand.opt.timestep, by_hand.opt.iterations, by_hand.opt.ls_iterations = 0.1 / 3, 3, 5
    by_hand.opt.tolerance = 1e-6
    by_hand.opt.disableflags |= refsafe
    got = np.asarray(traj.objects)
    np.testing.assert_allclose(got, _replay_objects(by_hand, c, obs, ctrl, 3), atol=_C_TOLERANCE, rtol=0)
    assert got[:, -1, 0, 0].max() - float(obs.qpos[c.object_qpos[0, 0]]) > 0.01  # pushed
    by_hand.opt.disableflags &= ~refsafe
    assert np.abs(got - _replay_objects(by_hand, c, obs, ctrl, 3)).max() > 1e-4
    with pytest.raises(ValueError, match=r"opt\.iterations"):
        physics_backend("c", c.mj_model, model)


# Of the look-ahead's returns at a planning solver setting against the full settings (6, 10,
# 1e-8) on these pushes: as far as MJX and C MuJoCo part at full settings (MJX_TOLERANCE).
@pytest.mark.parametrize("setting", SETTINGS_WITHIN)
@pytest.mark.parametrize("scene", [0, 1])
def test_plan_solver_returns_against_full_settings(setting, scene, scenes):
    """The C look-ahead's returns with a looser solver, pushing, against the full settings.

    Within the MJX-against-C tolerance of the full settings' returns, with the same best
    sample. Measured on these two pushes (2026-12-24), the largest difference of return:
    tolerance 1e-4 within; tolerance 1e-3 6.9e-3 (scene 1); 4 iterations 5.0e-3 and 3
    iterations 3.0e-3 (scene 0); 2 iterations with 4 line-search iterations 3.3e-2; on the
    pusher's study scene one iteration parts by up to 3 (the returns' range there: 2.4e-2).
    Only the settings this gate admits are listed in :data:`SETTINGS_WITHIN`.
    """
    from rmpc_jax.scene.compile import PlanSolver

    full = scenes[scene]
    obs = at(full, behind_target(full))
    w = rmp.sample_weights(jax.random.PRNGKey(1), K, include_default=True)

    def returns(c):
        spec = make_spec(c)
        config = rollout.LookaheadConfig(H, spec.substeps, physics=CPhysics(c.lookahead_mj_model))
        f = jax.jit(lambda p, obs: rollout.lookahead(
            config, p.lookahead_model()[0], start_data(p, obs), rmp_policy(spec, p.arrays),
            controller(spec), w, task(spec, p.arrays)))  # fmt: skip
        return np.asarray(f(scene_params(c), obs).returns)

    ref = returns(full)
    got = returns(compile_scene(full.scene, plan_solver=PlanSolver.parse(setting)))
    np.testing.assert_allclose(got, ref, atol=MJX_TOLERANCE, rtol=0)
    assert np.ptp(ref) > 10 * MJX_TOLERANCE and np.argmax(got) == np.argmax(ref)
