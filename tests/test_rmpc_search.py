"""RMPC's weight search: the unit space, the CEM step's contract, behaviour and checks."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jit_check import assert_step_compiles_once

from rmpc_jax import rmp
from rmpc_jax.physics import rollout
from rmpc_jax.physics.c import CPhysics
from rmpc_jax.planners import (
    Observation,
    cem,
    make_planner,
    make_spec,
    observe,
    sample,
    scene_params,
)
from rmpc_jax.planners.base import approach_potential, controller, rmp_policy, start_data, task
from rmpc_jax.planners.rmpc import CemState, RmpcConfig
from rmpc_jax.planners.search import (
    TIE_TOLERANCE,
    all_tied,
    choose,
    from_unit,
    sample_around,
    to_unit,
)
from rmpc_jax.scene import Scene, compile_scene

K, H = 8, 6


def push_scene(target="sugar_box", can=(0.3, 0.12), robot=(-0.12, 0.0), **overrides) -> Scene:
    """The target at the origin, one can, the goal 0.5 m along +x, the robot behind."""
    return Scene.from_dict(
        {
            "version": 1,
            "workspace": {"x": [-0.6, 0.9], "y": [-0.6, 0.6]},
            "robot": {"kind": "pusher", "x": robot[0], "y": robot[1], "yaw": 0.0},
            "objects": [
                {"category": target, "x": 0.0, "y": 0.0, "yaw": 0.0, **overrides},
                {"category": "tomato_soup_can", "x": can[0], "y": can[1]},
            ],
            "target": 0,
            "goal": {"x": 0.5, "y": 0.0, "tolerance": 0.05},
        }
    )


@pytest.fixture(scope="module")
def scenes():
    """Two scenes of one template."""
    a = compile_scene(push_scene())
    b = compile_scene(push_scene("cracker_box", (0.35, -0.1), (-0.15, 0.05), mass=0.3))
    assert a.template == b.template
    return a, b


def test_choice_breaks_ties_of_the_return_by_the_terminal_value():
    """Lexicographic: the best return wins; returns within the tolerance go by the value."""
    pick = jax.jit(choose)

    def best(ret, val):
        return int(pick(jnp.asarray(ret, jnp.float32), jnp.asarray(val, jnp.float32)))

    t = TIE_TOLERANCE
    assert best([0.0, 0.0, 0.0, 0.0], [-0.5, -0.2, -0.9, -0.2]) == 1  # all tied: best value, first
    assert best([0.0, 2 * t, 0.0], [0.0, -9.0, 5.0]) == 1  # a clear best return ignores values
    assert best([0.01, 0.01 - t / 2, 0.0], [-1.0, -0.5, 3.0]) == 1  # within the tolerance: value
    # A non-finite rollout (-inf return) never wins, whatever its value.
    assert best([-np.inf, 0.0, 0.0], [9.0, -1.0, -2.0]) == 1
    # Tied samples without a finite value fall back to the plain argmax of the returns.
    assert best([0.0, 0.3, 0.3], [5.0, -np.inf, -np.inf]) == 1
    assert best([-np.inf, -np.inf], [-np.inf, -np.inf]) == 0


def test_unit_space_round_trip_and_uniform_draws():
    """A uniform draw in unit space is rmp.sample_weights' draw; to_unit inverts from_unit."""
    key = jax.random.PRNGKey(3)
    t = rmp.weight_noise(key, 16)
    np.testing.assert_allclose(np.asarray(from_unit(t)), np.asarray(rmp.sample_weights(key, 16)),
                               rtol=1e-5, atol=1e-6)  # fmt: skip
    ranges = np.asarray(rmp.DEFAULT_RANGES)
    free = ranges[:, 1] > ranges[:, 0]  # a pinned weight maps to 0 (next test)
    back = np.asarray(to_unit(from_unit(t)))
    np.testing.assert_allclose(back[:, free], np.asarray(t)[:, free], atol=1e-5)
    assert np.all(back[:, ~free] == 0.0)
    np.testing.assert_allclose(np.asarray(from_unit(jnp.zeros(rmp.NUM_WEIGHTS))), ranges[:, 0],
                               rtol=1e-6)  # fmt: skip
    high = from_unit(jnp.full(rmp.NUM_WEIGHTS, 2.0))  # clipped to the box
    np.testing.assert_allclose(np.asarray(high), ranges[:, 1], rtol=1e-6)


def test_a_fixed_weight_stays_fixed_in_unit_space():
    """A range with low == high pins its weight under from_unit, whatever the unit value."""
    i = rmp.WEIGHT_NAMES.index("stage_distance")
    ranges = np.array(rmp.DEFAULT_RANGES)
    ranges[i] = 0.07
    z = jax.random.normal(jax.random.PRNGKey(4), (32, rmp.NUM_WEIGHTS)) + 0.5
    w = np.asarray(from_unit(z, ranges))
    np.testing.assert_allclose(w[:, i], 0.07, rtol=1e-6)
    others = np.delete(np.arange(rmp.NUM_WEIGHTS), i)
    np.testing.assert_array_equal(w[:, others], np.asarray(from_unit(z))[:, others])
    assert np.all(np.asarray(to_unit(w, ranges))[:, i] == 0.0)


def test_cem_step_jits_once(scenes):
    """One trace and one executable over 2 steps on each of 2 scenes of a template."""
    c0, c1 = scenes
    planner = make_planner(c0, "rmpc", samples=K, horizon=3, backend="c", search="cem",
                           iterations=3, elites=3)  # fmt: skip
    def check(state):
        assert np.all((np.asarray(state.mean) >= 0) & (np.asarray(state.mean) <= 1))
        assert np.all(np.asarray(state.std) >= 0.02 - 1e-7)

    assert_step_compiles_once(planner, (c0, c1), check_state=check)


def sample_lookahead(spec, params, obs, weights, physics, **kw):
    """The step's look-ahead written out: K = len(weights) RMPflow rollouts of H steps."""
    return rollout.lookahead(
        rollout.LookaheadConfig(H, spec.substeps, physics=physics), params.lookahead_model()[0],
        start_data(params, obs), rmp_policy(spec, params.arrays), controller(spec), weights,
        task(spec, params.arrays), **kw,
    )  # fmt: skip


def test_sample_search_is_plain_rmpc(scenes):
    """``search="sample"`` is the paper's step: one draw of K, argmax.

    Same program: ``iterations`` filled in and given lower to the same StableHLO text (so
    they compile to the same bits); against the step written out here, the same winner and
    key.
    """
    c = scenes[0]
    kw = dict(samples=K, horizon=H, backend="c")
    plain = make_planner(c, "rmpc", search="sample", **kw)
    explicit = make_planner(c, "rmpc", search="sample", iterations=1, **kw)
    params, obs, key = scene_params(c), observe(c), jax.random.PRNGKey(5)
    state_a, state_b = plain.init(key, params), explicit.init(key, params)
    spec = plain.spec

    cphys = CPhysics(c.lookahead_mj_model)

    @jax.jit
    def reference(state, obs):
        key, sub = jax.random.split(state.key)
        traj = sample_lookahead(spec, params, obs, sample_around(sub, state.mean, K), cphys)
        best = jnp.argmax(traj.returns)
        return spec.robot.clip_action(spec.robot_params, traj.first_action[best]), key, best

    step_a = jax.jit(plain.step)
    program = step_a.lower(state_a, obs).as_text()
    assert jax.jit(explicit.step).lower(state_b, obs).as_text() == program
    # The comparison sees a change: one sample more is another program.
    other = make_planner(c, "rmpc", search="sample", **{**kw, "samples": K + 1})
    assert jax.jit(other.step).lower(other.init(key, params), obs).as_text() != program
    for _ in range(2):
        u_ref, key_ref, best_ref = reference(state_a, obs)
        u_a, state_a = step_a(state_a, obs)
        # Two programs: XLA may fuse the field differently (measured 3e-8).
        np.testing.assert_allclose(np.asarray(u_a), np.asarray(u_ref), rtol=0, atol=1e-6)
        np.testing.assert_array_equal(np.asarray(state_a.key), np.asarray(key_ref))
        assert int(state_a.last_best) == int(best_ref)
        obs = Observation(obs.qpos + 1e-3, obs.qvel)


def test_tie_break_ranks_flat_returns_by_the_approach_distance(scenes):
    """``tie_break=True`` with flat returns: the sample that ends nearest the pre-push point.

    The robot is far from the target, nothing is pushed within H and every return is 0; the
    winner is the one the step written out here (``rollout.lookahead(terminal=...)`` and
    ``choose``) finds.
    """
    c = scenes[0]
    planner = make_planner(c, "rmpc", samples=K, horizon=H, backend="c", search="sample",
                           tie_break=True)  # fmt: skip
    params, key = scene_params(c), jax.random.PRNGKey(3)
    obs0 = observe(c)
    obs = Observation(obs0.qpos.at[c.robot_qpos[:2]].set(jnp.array([-0.45, 0.35])), obs0.qvel)
    spec, cphys = planner.spec, CPhysics(c.lookahead_mj_model)

    @jax.jit
    def reference(state, obs):
        _, sub = jax.random.split(state.key)
        traj = sample_lookahead(spec, params, obs, sample_around(sub, state.mean, K), cphys,
                                terminal=approach_potential(spec, params.arrays, 1.0))  # fmt: skip
        return traj.returns, traj.terminal, choose(traj.returns, traj.terminal)

    state = planner.init(key, params)
    returns, value, best = reference(state, obs)
    returns, value = np.asarray(returns), np.asarray(value)
    assert np.max(np.abs(returns)) < TIE_TOLERANCE  # flat: the plain argmax would take row 0
    assert int(best) == int(np.argmax(value)) and int(best) != 0
    assert int(state.tied_count) == 0
    _, state = jax.jit(planner.step)(state, obs)
    assert int(state.last_best) == int(best)
    assert int(state.tied_count) == 1  # the step's returns ranked nothing: counted


def test_hold_keeps_the_last_winner_unless_beaten_by_more_than_hold(scenes):
    """``hold=h``: row 1 is the last step's winner, kept unless a return beats it by > h.

    Or unless the returns all tie: then the step chooses as without hold.

    On a push (returns that rank), two states whose held weights are two of a draw's samples,
    the runner-up and the worst, and ``h`` between their gaps to the best: the first is kept,
    the second beaten, and in both the winner is the one the rule written out here picks
    from the same look-ahead; it becomes the next step's held weights. One planner compiled.
    """
    c = scenes[0]
    params, obs, key = scene_params(c), behind_target(c), jax.random.PRNGKey(4)
    spec, cphys = make_spec(c), CPhysics(c.lookahead_mj_model)

    @jax.jit
    def reference(state, obs):
        _, sub = jax.random.split(state.key)
        weights = sample_around(sub, state.mean, K).at[1].set(state.held)
        traj = sample_lookahead(spec, params, obs, weights, cphys)
        return weights, traj.returns

    def holding(state, held):
        return sample.RmpcState(**{**vars(state), "held": jnp.asarray(held)})

    kw = dict(samples=K, horizon=H, backend="c", search="sample")
    state = make_planner(c, "rmpc", hold=0.0, **kw).init(key, params)  # init compiles nothing
    np.testing.assert_array_equal(np.asarray(state.held), np.asarray(rmp.default_weights()))
    weights, returns = (np.asarray(a) for a in reference(state, obs))
    others = np.array([0, *range(2, K)])  # row 1 is replaced by the held weights
    order = others[np.argsort(-returns[others])]
    top, second, worst = returns[order[0]], returns[order[1]], returns[order[-1]]
    assert top > second > worst, returns
    hold = float(top - second + 0.5 * (second - worst))  # kept: the runner-up; beaten: the worst
    planner = make_planner(c, "rmpc", hold=hold, **kw)
    step = jax.jit(planner.step)
    for held, kept in ((weights[order[1]], True), (weights[order[-1]], False)):
        s = holding(state, held)
        w, r = (np.asarray(a) for a in reference(s, obs))
        assert not bool(all_tied(jnp.asarray(r)))
        expect = 1 if r[1] >= r.max() - np.float32(hold) else int(np.argmax(r))
        assert (expect == 1) == kept, (r, hold)  # both branches of the rule are seen
        _, after = step(s, obs)
        assert int(after.last_best) == expect
        np.testing.assert_array_equal(np.asarray(after.held), w[expect])
    # The robot far from the target: every return 0, tied; the step chooses as without hold
    # (row 0, the mean), and holds that.
    far = Observation(obs.qpos.at[c.robot_qpos[:2]].set(jnp.array([-0.45, 0.35])), obs.qvel)
    s = holding(state, weights[order[1]])
    w, r = (np.asarray(a) for a in reference(s, far))
    assert bool(all_tied(jnp.asarray(r))), r
    _, after = step(s, far)
    assert int(after.last_best) == 0
    np.testing.assert_array_equal(np.asarray(after.held), w[0])


def test_all_tied_counts_only_steps_whose_returns_rank_nothing():
    t = TIE_TOLERANCE
    assert bool(all_tied(jnp.zeros(4)))
    assert bool(all_tied(jnp.array([0.0, 0.5 * t, -jnp.inf, 0.0])))  # a non-finite rollout ranks nothing
    assert bool(all_tied(jnp.full(3, -jnp.inf)))
    assert not bool(all_tied(jnp.array([0.0, 2.0 * t, 0.0])))
    assert not bool(all_tied(jnp.array([-1.0, 0.0, -jnp.inf])))


def behind_target(compiled) -> Observation:
    """The initial observation with the robot touching the target's -x face."""
    hx = float(compiled.arrays.shapes[0, 0])
    x = -hx - float(compiled.arrays.robot_half[0]) - 0.003
    obs = observe(compiled)
    return Observation(obs.qpos.at[compiled.robot_qpos[:2]].set(jnp.array([x, 0.0])), obs.qvel)


def test_refinement_finds_better_weights(scenes):
    """On a push, more iterations find a better rollout.

    And the refitted distribution's samples score higher on average than the first's.
    """
    c = scenes[0]
    params, obs, key = scene_params(c), behind_target(c), jax.random.PRNGKey(2)
    best = {}
    for n in (1, 4):
        planner = make_planner(c, "rmpc", samples=K, horizon=H, backend="c", search="cem",
                               iterations=n, elites=2)  # fmt: skip
        _, state = jax.jit(planner.step)(planner.init(key, params), obs)
        best[n] = (float(state.best_return), state)
    # The first iteration draws the same samples (same key), and the best is kept.
    assert best[4][0] > best[1][0] + 1e-3, best
    refined = best[4][1]
    spec = planner.spec
    cphys = CPhysics(c.lookahead_mj_model)

    @jax.jit
    def mean_return(unit_mean):
        eps = jax.random.normal(jax.random.PRNGKey(9), (32, rmp.NUM_WEIGHTS))
        z = unit_mean[None, :] + 0.25 * eps
        traj = rollout.lookahead(
            rollout.LookaheadConfig(H, spec.substeps, physics=cphys), params.lookahead_model()[0],
            start_data(params, obs), rmp_policy(spec, params.arrays), controller(spec),
            from_unit(z), task(spec, params.arrays),
        )  # fmt: skip
        return jnp.mean(traj.returns)

    before = float(mean_return(to_unit(rmp.default_weights())))
    after = float(mean_return(refined.mean))
    assert after > before + 1e-3, (before, after)


@pytest.mark.parametrize(
    ("config", "field"),
    [
        (dict(search="mppi"), "search: unknown 'mppi'"),
        (dict(iterations=0, search="cem"), "iterations: must be a positive integer"),
        (dict(search="sample", iterations=3), "iterations: search='sample' draws once"),
        (dict(search="sample", elites=2), "elites: only for search='cem'"),
        (dict(search="cem", elites=0), "elites: must be a positive integer"),
        (dict(search="cem", elites=K + 1), "elites: must be <= samples"),
        (dict(search="cem", samples=2), "samples: search='cem' needs >= 3"),
        (dict(search="cem", keep_best=True), "keep_best: only for search='sample'"),
        (dict(search="cem", std_init=0.0), "std_init: must be a number in"),
        (dict(search="cem", std_min=0.5, std_init=0.2), "std_min: must be a number in"),
        (dict(search="cem", std_min=-0.1), "std_min: must be a number in"),
        (dict(search="cem", tie_break=True), "tie_break: only for search='sample'"),
        (dict(tie_break="yes"), "tie_break: must be True or False"),
        (dict(hold=-0.1), "hold: must be None"),
        (dict(hold="1"), "hold: must be None"),
        (dict(search="cem", hold=0.01), "hold: only for search='sample'"),
        (dict(search="sample", keep_best=True, hold=0.01), "hold: only for search='sample' without"),
        (dict(search="sample", samples=1, hold=0.01), "hold: needs samples >= 2"),
    ],
)
def test_bad_settings_name_the_field(scenes, config, field):
    with pytest.raises(ValueError, match=field):
        make_planner(scenes[0], "rmpc", **{"samples": K, **config})


def test_config_fills_the_elites_and_a_search_builds_only_its_own(scenes):
    """``RmpcConfig`` resolves CEM's default E; each search module refuses the other's config."""
    assert RmpcConfig(samples=K, search="cem").elites == max(2, K // 8)
    assert RmpcConfig(samples=K).elites is None
    spec, params = make_spec(scenes[0]), scene_params(scenes[0])
    with pytest.raises(ValueError, match="^search: 'cem'"):
        sample.make(spec, params, RmpcConfig(samples=K, search="cem"))
    with pytest.raises(ValueError, match="^search: 'sample'"):
        cem.make(spec, params, RmpcConfig(samples=K))
    assert isinstance(cem.make(spec, params, RmpcConfig(samples=K, search="cem")).init(
        jax.random.PRNGKey(0)), CemState)  # fmt: skip
