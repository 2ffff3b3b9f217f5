"""The closed loop: statistics, the MJX and host runners, compile counts and divergence.

Compiles little: the direct planner's step (no look-ahead), the scanned MJX episode of it
for S = 2 scenes, and MJX's control step for the host-loop comparison.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scene_dicts import make_scene

from rmpc_jax.loop import (
    DIVERGED_MARGIN,
    DIVERGED_SPEED,
    MjxWorld,
    PerturbedWorld,
    cut_episode,
    jit_planner,
    run_episodes,
    run_host_episode,
    run_host_episodes,
    stack_params,
    summarize,
)
from rmpc_jax.loop.log import tied_steps_of
from rmpc_jax.planners import make_planner, scene_params
from rmpc_jax.scene import Scene, compile_scene

# The scanned and the host-loop episode run the same MJX physics, compiled as one scan or
# as one call per control step; XLA may fuse them differently (float32 rounding).
HOST_VS_SCAN_TOL = 1e-4  # m, rad


def pusher_scene(goal_y=0.0, robot=(-0.3, 0.0), can=(0.3, 0.25), goal_x=0.5) -> Scene:
    """A sugar box to push 0.5 m along x and a soup can off the line: one template."""
    objects = [{"category": "sugar_box", "x": 0.0, "y": 0.0, "yaw": 0.0},
               {"category": "tomato_soup_can", "x": can[0], "y": can[1]}]  # fmt: skip
    return make_scene("pusher", (*robot, 0.0), objects, goal=(goal_x, goal_y), workspace=((-0.6, 0.9), (-0.6, 0.6)))


@pytest.fixture(scope="module")
def scenes():
    a = compile_scene(pusher_scene())
    b = compile_scene(pusher_scene(goal_y=0.15, robot=(-0.3, -0.1), can=(0.35, -0.3)))
    assert a.template == b.template
    return a, b


@pytest.fixture(scope="module")
def direct(scenes):
    return make_planner(scenes[0], "direct")


# --------------------------------------------------------------------------- statistics


def test_summary_statistics_by_hand():
    # N = 2 objects, target first; qpos = (robot x, y, target x, y, yaw, obstacle x, y, yaw).
    q = np.zeros((5, 8), np.float32)
    q[:, 2] = [0.0, 0.1, 0.2, 0.3, 0.3]  # target moves toward the goal at x = 0.3
    q[:, 5] = [1.0, 1.0, 1.003, 1.003, 1.003]  # obstacle pushed 3 mm in step 2
    q[:, 7] = [0.0, 0.05, 0.05, 0.05, 0.05]  # and turned ~2.9 degrees in step 1
    oq = np.array([[2, 3, 4], [5, 6, 7]])
    log = summarize(jnp.asarray(q), jnp.zeros((4, 4)), jnp.array([0.3, 0.0]), 0.01, oq, 0)
    assert bool(log.success)
    assert int(log.steps) == 3
    assert int(log.collision_events) == 2
    assert float(log.collision_ratio) == pytest.approx(2 / 3)
    assert float(log.final_distance) == pytest.approx(0.0, abs=1e-6)
    assert not bool(log.diverged)
    assert int(log.tied_steps) == 0  # no planner counts given: no tied step
    # Tied look-ahead steps count within the trajectory only (3 steps here).
    tied = summarize(jnp.asarray(q), jnp.zeros((4, 4)), jnp.array([0.3, 0.0]), 0.01, oq, 0,
                     tied=np.array([True, False, True, True]))  # fmt: skip
    assert int(tied.tied_steps) == 2
    assert tied_steps_of(jnp.array([0, 1, 1, 2, 0])).tolist() == [False, True, False, True, False]
    cut = cut_episode(tied, jnp.array([0.3, 0.0]), 0.01, oq, 1)
    assert int(cut.steps) == 1 and int(cut.tied_steps) == 1  # its one step was tied


def test_summary_ends_the_trajectory_where_the_world_diverged():
    """With ``end`` = 2 the goal reached at step 3 does not count, nor does a later push."""
    q = np.zeros((5, 8), np.float32)
    q[:, 2] = [0.0, 0.1, 0.2, 0.3, 0.3]
    q[:, 5] = [1.0, 1.003, 1.003, 1.003, 1.1]  # pushed in step 1, and in step 4 (after end)
    oq = np.array([[2, 3, 4], [5, 6, 7]])
    log = summarize(jnp.asarray(q), jnp.zeros((4, 4)), jnp.array([0.3, 0.0]), 0.01, oq, 0,
                    end=2, diverged=True)  # fmt: skip
    assert not bool(log.success)
    assert int(log.steps) == 2
    assert int(log.collision_events) == 1
    assert float(log.final_distance) == pytest.approx(0.1, abs=1e-6)  # at qpos[2]
    assert bool(log.diverged)
    # Diverged in the very first step: a trajectory of one step, not a division by zero.
    first = summarize(jnp.asarray(q), jnp.zeros((4, 4)), jnp.array([0.3, 0.0]), 0.01, oq, 0, end=0)
    assert int(first.steps) == 1 and np.isfinite(float(first.collision_ratio))


# --------------------------------------------------------------------------- runners


def test_batched_scan_matches_the_host_loop(scenes, direct):
    """S = 2 scanned MJX episodes (one vmapped call) against the Python loop on MjxWorld."""
    a, b = scenes
    batch = run_episodes([a, b], direct, T=20)
    assert batch.qpos.shape == (2, 21, a.mj_model.nq)
    keys = jax.random.split(jax.random.PRNGKey(0), 2)
    params = scene_params(b)
    host = run_host_episode(direct, MjxWorld(params, direct.spec.substeps), 20, keys[1], params)
    np.testing.assert_allclose(np.asarray(batch.qpos[1]), np.asarray(host.qpos), atol=HOST_VS_SCAN_TOL)
    np.testing.assert_allclose(np.asarray(batch.actions[1]), np.asarray(host.actions), atol=1e-3)
    assert int(batch.steps[1]) == int(host.steps)
    assert not bool(jnp.any(batch.diverged)) and not bool(host.diverged)
    # The robot moved toward the box: the loop did drive the world.
    assert np.linalg.norm(np.asarray(host.qpos[-1, :2] - host.qpos[0, :2])) > 0.1


def _scanned_episode(planner, T):
    """The episode as one ``lax.scan`` over all T steps (the loop before the early exit)."""
    from rmpc_jax.loop.log import planner_nan_count
    from rmpc_jax.physics.mjx import physics_step
    from rmpc_jax.planners import Observation

    spec, oq = planner.spec, planner.spec.oq()

    def run(params, key):
        state = planner.init(key, params)
        goal, tol = params.arrays.goal, params.arrays.tolerance

        def body(carry, _):
            d, state, done = carry
            u, state = planner.step(state, Observation(d.qpos, d.qvel))
            u = jnp.where(done, jnp.zeros_like(u), u)
            d = physics_step(params.model, d, spec.robot.action_to_ctrl(spec.robot_params, u), spec.substeps)
            reached = jnp.linalg.norm(d.qpos[oq[0, :2]] - goal) <= tol
            return (d, state, done | reached), (d.qpos, u)

        (_, state, _), (qs, us) = jax.lax.scan(body, (params.data, state, jnp.bool_(False)), None, length=T)
        return summarize(jnp.concatenate([params.data.qpos[None], qs]), us, goal, tol, oq,
                         planner_nan_count(state))  # fmt: skip

    return run


def test_a_solved_episode_ends_the_loop_with_the_statistics_of_the_full_scan(scenes, direct):
    """Success ends the MJX episode; its statistics and states up to success are the scan's."""
    a, _ = scenes
    near = compile_scene(pusher_scene(robot=(-0.2, 0.0), goal_x=0.08))
    assert near.template == a.template
    T = 20
    batch = run_episodes([near, a], direct, T=T)
    params = stack_params([scene_params(near), scene_params(a)])
    keys = jax.random.split(jax.random.PRNGKey(0), 2)
    ref = jax.jit(jax.vmap(_scanned_episode(direct, T)))(params, keys)
    assert bool(batch.success[0]) and not bool(batch.success[1]), np.asarray(batch.steps)  # one solved, one not
    for name in ("success", "steps", "collision_events", "nan_count", "diverged"):
        np.testing.assert_array_equal(np.asarray(getattr(batch, name)), np.asarray(getattr(ref, name)), name)
    np.testing.assert_allclose(np.asarray(batch.final_distance), np.asarray(ref.final_distance), atol=1e-6)
    n = int(batch.steps[0])
    np.testing.assert_array_equal(np.asarray(batch.qpos[0, : n + 1]), np.asarray(ref.qpos[0, : n + 1]))
    np.testing.assert_array_equal(np.asarray(batch.qpos[1]), np.asarray(ref.qpos[1]))
    # After its success the solved episode stands still: the loop did not step it further.
    assert np.all(np.asarray(batch.qpos[0, n:]) == np.asarray(batch.qpos[0, n]))
    assert np.all(np.asarray(batch.actions[0, n:]) == 0)
    assert not np.all(np.asarray(ref.qpos[0, n:]) == np.asarray(ref.qpos[0, n]))  # the scan's did move


def _counted(world, calls):
    """``world`` whose ``step`` counts its calls in ``calls["step"]``."""
    step = world.step

    def counted(ctrl):
        calls["step"] += 1
        return step(ctrl)

    world.step = counted
    return world


def test_a_solved_host_world_ends_at_its_success(scenes, direct):
    """The host loop observes and steps a solved world no further (world version 3).

    Its statistics and states up to success are those of the episode whose budget ends
    there; the other world of the batch runs its whole budget.
    """
    a, _ = scenes
    near = compile_scene(pusher_scene(robot=(-0.2, 0.0), goal_x=0.08))
    n = direct.spec.substeps
    params = stack_params([scene_params(near), scene_params(a)])
    keys = jax.random.split(jax.random.PRNGKey(0), 2)

    def run(T):
        calls = {"step": 0, "seen": 0}

        def hook(world, obs):
            calls["seen"] += 1
            return obs

        worlds = [_counted(PerturbedWorld(c, np.random.default_rng(7), n), calls) for c in (near, a)]
        return run_host_episodes(direct, worlds, T, keys, params, on_step=[hook, hook]), calls

    T = 20
    logs, calls = run(T)
    assert bool(logs.success[0]) and not bool(logs.success[1]), np.asarray(logs.steps)
    s = int(logs.steps[0])
    assert 1 <= s < T
    assert calls == {"step": s + T, "seen": s + T}  # world 0 s times, world 1 all T
    qpos, actions = np.asarray(logs.qpos), np.asarray(logs.actions)
    assert qpos.shape[1] == T + 1 and np.all(qpos[0, s:] == qpos[0, s])
    assert np.all(actions[0, s:] == 0) and np.any(actions[0, :s] != 0)
    cut, cut_calls = run(s)  # the budget ends where world 0 succeeds
    assert cut_calls == {"step": 2 * s, "seen": 2 * s}
    for name in ("success", "steps", "collision_events", "nan_count", "diverged"):
        assert np.asarray(getattr(logs, name))[0] == np.asarray(getattr(cut, name))[0], name
    assert float(logs.final_distance[0]) == float(cut.final_distance[0])
    np.testing.assert_array_equal(qpos[:, : s + 1], np.asarray(cut.qpos))


def test_batched_episodes_reject_mixed_templates(scenes):
    other = compile_scene(Scene.from_dict({**pusher_scene().to_dict(), "objects": [
        {"category": "sugar_box", "x": 0.0, "y": 0.0, "yaw": 0.0}]}))  # fmt: skip
    with pytest.raises(ValueError, match="templates"):
        run_episodes([scenes[0], other], make_planner(other, "rmp"), T=2)
    with pytest.raises(ValueError, match="different templates"):
        stack_params([scene_params(scenes[0]), scene_params(other)])


def test_host_episodes_compile_once_per_template(scenes):
    """Two scenes of a template, one after the other and then batched: one executable each."""
    planner = make_planner(scenes[0], "direct")  # its own: no other test's calls in its caches
    jitted = jit_planner(planner)
    assert jit_planner(planner) is jitted  # the one place that jits keeps its wrappers
    n = planner.spec.substeps
    for c, seed in zip(scenes, (1, 2)):
        world = PerturbedWorld(c, np.random.default_rng(seed), n)
        log = run_host_episode(planner, world, 3, jax.random.PRNGKey(seed), scene_params(c))
        assert log.qpos.shape == (4, c.mj_model.nq)
    assert jitted.init._cache_size() == 1
    assert jitted.step._cache_size() == 1, "the second scene (or step) compiled the step again"
    params = stack_params([scene_params(c) for c in scenes])
    keys = jax.random.split(jax.random.PRNGKey(0), 2)
    for seed in (3, 4):
        worlds = [PerturbedWorld(c, np.random.default_rng(seed), n) for c in scenes]
        logs = run_host_episodes(planner, worlds, 3, keys, params)
        assert logs.qpos.shape == (2, 4, scenes[0].mj_model.nq)
    assert jitted.batched_init._cache_size() == 1
    assert jitted.batched_step._cache_size() == 1
    assert jitted.to_ctrl._cache_size() == 2  # (1, 4) for single episodes, (2, 4) batched


# --------------------------------------------------------------------------- divergence


def _diverging_world(c, seed, timestep):
    """A PerturbedWorld whose C MuJoCo timestep is ``timestep`` (nominal 0.005 s)."""
    world = PerturbedWorld(c, np.random.default_rng(seed), 5)
    world.model.opt.timestep = timestep  # keeps its steps per control step: a longer step
    return world


def test_a_diverging_world_ends_its_episode_at_its_last_state_within_bounds(scenes, direct):
    """40x the timestep makes C MuJoCo blow up in a few control steps, finite but absurd."""
    c = scenes[0]
    world = _diverging_world(c, 0, 0.2)
    T = 8
    log = run_host_episode(direct, world, T, jax.random.PRNGKey(0), scene_params(c))
    assert world.diverged and bool(log.diverged)
    steps = int(log.steps)
    assert 1 <= steps < T
    q = np.asarray(log.qpos)
    # Frozen at the last state within bounds; after the action that diverged, no more.
    np.testing.assert_array_equal(q[steps:], np.broadcast_to(q[steps], q[steps:].shape))
    assert np.all(np.asarray(log.actions)[steps + 1 :] == 0)
    ws = c.scene.workspace
    xy = q[:, np.r_[c.robot_qpos[:2], c.object_qpos[:, :2].ravel()]].reshape(len(q), -1, 2)
    lo, hi = np.array([ws.x[0], ws.y[0]]), np.array([ws.x[1], ws.y[1]])
    assert np.all((xy > lo - DIVERGED_MARGIN) & (xy < hi + DIVERGED_MARGIN))
    # The final distance is the frozen state's, within the bounds: not the km of a diverged state.
    goal = np.asarray(c.arrays.goal)
    np.testing.assert_allclose(float(log.final_distance),
                               np.linalg.norm(q[steps, c.object_qpos[0, :2]] - goal), rtol=1e-5)
    assert float(log.final_distance) < np.linalg.norm(hi - lo + 2 * DIVERGED_MARGIN)
    assert int(log.nan_count) == 0
    # reset() clears the flag; the nominal timestep never trips it.
    world.reset()
    assert not world.diverged
    sane = PerturbedWorld(c, np.random.default_rng(0), 5)
    ok = run_host_episode(direct, sane, T, jax.random.PRNGKey(0), scene_params(c))
    assert not sane.diverged and not bool(ok.diverged) and int(ok.steps) == T


def test_divergence_bounds_on_speed_position_and_non_finite_states(scenes):
    c = scenes[0]
    world = PerturbedWorld(c, np.random.default_rng(0), 5)
    ctrl = np.zeros(world.model.nu)
    free = world.jnt[1]  # the soup can's free joint
    far = c.scene.workspace.x[1] + 2 * DIVERGED_MARGIN
    cases = {  # (state array, index, value) set between two control steps
        "speed": (world.data.qvel, free.dofadr[0], 2 * DIVERGED_SPEED),
        "position": (world.data.qpos, free.qposadr[0], far),
    }
    for name, (array, i, value) in cases.items():
        world.reset()
        world.step(ctrl)
        assert not world.diverged, name
        array[i] = value
        world.step(ctrl)
        assert world.diverged and world.resets == 0, name
        world.step(ctrl)
        assert world.diverged, f"{name}: the flag holds until reset()"
    # A non-finite state is C MuJoCo's own to catch: it resets the state (counted), which
    # is then within bounds again.
    world.reset()
    world.data.qpos[0] = np.inf
    world.step(ctrl)
    assert world.resets == 1 and not world.diverged


def test_a_diverged_world_in_a_batch_leaves_the_others_alone(scenes, direct):
    params = stack_params([scene_params(c) for c in scenes])
    keys = jax.random.split(jax.random.PRNGKey(0), 2)
    T = 6
    ref = run_host_episodes(direct, [PerturbedWorld(c, np.random.default_rng(7), 5) for c in scenes],
                            T, keys, params)  # fmt: skip
    worlds = [PerturbedWorld(scenes[0], np.random.default_rng(7), 5),
              _diverging_world(scenes[1], 7, 1.0)]  # fmt: skip
    logs = run_host_episodes(direct, worlds, T, keys, params)
    assert np.asarray(logs.diverged).tolist() == [False, True]
    np.testing.assert_allclose(np.asarray(logs.qpos[0]), np.asarray(ref.qpos[0]), atol=1e-6)
    assert int(logs.steps[1]) == 1  # diverged in its first control step
    np.testing.assert_array_equal(np.asarray(logs.qpos[1, 1:]),
                                  np.broadcast_to(np.asarray(logs.qpos[1, 0]), (T, logs.qpos.shape[-1])))  # fmt: skip


def test_a_padded_batch_steps_only_its_worlds_and_gives_what_copies_would(scenes, direct):
    """B = 2 planner rows for 1 world: the second row plans for the first world's view.

    sim_eval pads a unit's last chunk to its batch size with copies of the last scene; in
    the perturbed world the copies are not simulated. The one real episode must be the
    one that a simulated copy beside it gives, and the one that another scene beside it
    gives (rows of a vmapped step do not interact), exactly.
    """
    c0, c1 = scenes
    p0, p1 = scene_params(c0), scene_params(c1)
    k0, k1 = jax.random.split(jax.random.PRNGKey(0), 2)
    T = 6

    def world(c):
        return PerturbedWorld(c, np.random.default_rng(11), 5)

    copies = run_host_episodes(direct, [world(c0), world(c0)], T, jnp.stack([k0, k0]),
                               stack_params([p0, p0]))  # fmt: skip
    other = run_host_episodes(direct, [world(c0), world(c1)], T, jnp.stack([k0, k1]),
                              stack_params([p0, p1]))  # fmt: skip
    stepped = []

    class Counted(PerturbedWorld):
        def step(self, ctrl):
            stepped.append(1)
            return super().step(ctrl)

    padded = run_host_episodes(direct, [Counted(c0, np.random.default_rng(11), 5)], T,
                               jnp.stack([k0, k0]), stack_params([p0, p0]))  # fmt: skip
    assert len(stepped) == T  # one world stepped, not two
    assert padded.qpos.shape == (1, T + 1, c0.mj_model.nq)
    np.testing.assert_array_equal(np.asarray(copies.qpos[0]), np.asarray(copies.qpos[1]))  # copies agree
    for ref in (copies, other):
        for name in ("qpos", "actions", "success", "steps", "collision_events", "final_distance",
                     "nan_count", "diverged"):  # fmt: skip
            np.testing.assert_array_equal(np.asarray(getattr(padded, name))[0],
                                          np.asarray(getattr(ref, name))[0], name)  # fmt: skip
    with pytest.raises(ValueError, match="keys: 1 keys for 2 worlds"):
        run_host_episodes(direct, [world(c0), world(c1)], T, k0[None], stack_params([p0]))
    with pytest.raises(ValueError, match="on_step: 2 hooks for 1 worlds"):
        run_host_episodes(direct, [world(c0)], T, jnp.stack([k0, k0]), stack_params([p0, p0]),
                          on_step=[None, None])  # fmt: skip
