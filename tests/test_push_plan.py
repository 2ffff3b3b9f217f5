"""The push plan of legs (rmpc_jax.planners.push_plan) against analytic cases and a brute force."""

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from jit_check import assert_step_compiles_once

from rmpc_jax.planners import Observation, make_planner, observe, scene_params
from rmpc_jax.planners.base import Planner
from rmpc_jax.planners.push_plan import (
    LEG_COST,
    PATIENCE,
    PlannedState,
    plan_legs,
    plan_numpy,
    segment_distance,
    with_push_plan,
)
from rmpc_jax.scene import Scene, compile_scene
from rmpc_jax.scene.geometry import straight_push_blocked

R_T, R_ROBOT = 0.05, 0.1  # target and robot bounding radii (m)


CAR_HALF = (0.15, 0.095)  # the RC car's half extents (along, across), bounding radius 0.178 m
_PLAN = jax.jit(plan_legs)  # compiled once per obstacle count and footprint


def _plan(target, centres, radii, goal, prev=-2, robot_half=None, robot_radius=R_ROBOT):
    f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    half = None if robot_half is None else f32(robot_half)
    return _PLAN(f32(target), f32(R_T), f32(centres), f32(radii), f32(goal), f32(robot_radius),
                 jnp.int32(prev), robot_half=half)  # fmt: skip


def test_a_clear_line_is_one_leg_to_the_goal():
    plan = _plan([0, 0], [[0.5, 0.5]], [0.05], [1.0, 0.0])
    assert int(plan.legs) == 1 and int(plan.first) == -1
    np.testing.assert_allclose(plan.subgoal, [1.0, 0.0])
    assert float(plan.cost) == pytest.approx(1.0, abs=1e-6)  # the straight line's length


def test_an_obstacle_on_the_line_is_passed_by_a_waypoint_whose_legs_clear_it():
    target, goal, centre, radius = np.array([0.0, 0.0]), np.array([1.0, 0.0]), np.array([0.5, 0.0]), 0.05
    plan = _plan(target, [centre], [radius], goal)
    assert int(plan.legs) == 2 and int(plan.first) >= 0
    w = np.asarray(plan.subgoal)
    need = radius + R_T  # the swept target disc clears the obstacle's footprint on both legs
    for a, b in ((target, w), (w, goal)):
        assert float(segment_distance(jnp.asarray(a), jnp.asarray(b), jnp.asarray(centre))) >= need
    cost, path = plan_numpy(target, R_T, [centre], [radius], goal, R_ROBOT)
    assert float(plan.cost) == pytest.approx(cost, abs=1e-5) and len(path) == 1
    assert float(plan.cost) > np.linalg.norm(goal - target) + LEG_COST  # a detour, priced


def test_a_straight_push_under_way_is_kept_while_its_sweep_clears():
    """An obstacle within the margin of the line: a new plan goes round, a held push goes on.

    The straight push already chosen is kept while its sweep clears by HELD_MARGIN, with no
    pre-push pose check (the robot is there).
    """
    from rmpc_jax.planners.push_plan import HELD_MARGIN, MARGIN

    target, goal = [0.0, 0.0], [0.4, 0.0]
    gap = R_T + 0.05 + 0.5 * (MARGIN + HELD_MARGIN)  # between the two clearances
    centre = [[0.3, gap]]
    fresh = _plan(target, centre, [0.05], goal)  # no plan before: the margin applies
    assert int(fresh.legs) >= 2
    held = _plan(target, centre, [0.05], goal, prev=-1)
    assert int(held.legs) == 1 and int(held.first) == -1
    np.testing.assert_allclose(held.aim, goal)
    # An obstacle that the sweep would touch ends the held push too.
    touching = _plan(target, [[0.3, R_T + 0.05 - 0.01]], [0.05], goal, prev=-1)
    assert int(touching.legs) != 1


def _clear_push(a, b, centres, radii):
    """Whether the target's disc swept from ``a`` to ``b`` keeps the plan's margin from every obstacle."""
    from rmpc_jax.planners.push_plan import MARGIN

    return all(float(segment_distance(jnp.asarray(a, jnp.float32), jnp.asarray(b, jnp.float32),
                                      jnp.asarray(c, jnp.float32))) >= r + R_T + MARGIN - 1e-5
               for c, r in zip(centres, radii))  # fmt: skip


def test_the_aim_slides_past_the_waypoint_as_the_next_leg_comes_into_view():
    """The aim is a clear push from the target, on the second leg; here past the waypoint."""
    goal, radius = np.array([1.0, 0.0]), 0.05
    slid = False
    for start, centre in (([-0.29, -0.03], [0.645, 0.012]), ([-0.13, -0.076], [0.354, 0.066]),
                          ([0.3, 0.0], [0.5, 0.0]), ([-1.0, 0.0], [0.5, 0.0])):  # fmt: skip
        plan = _plan(start, [centre], [radius], goal)
        assert int(plan.legs) == 2
        aim, w1 = np.asarray(plan.aim), np.asarray(plan.subgoal)
        assert _clear_push(start, aim, [centre], [radius])
        t = np.dot(aim - w1, goal - w1) / np.dot(goal - w1, goal - w1)
        np.testing.assert_allclose(aim, w1 + t * (goal - w1), atol=1e-5)  # on the leg w1 -> goal
        assert -1e-6 <= t < 1.0
        slid |= t > 0.05
    assert slid, "an obstacle off the line lets the push aim past the waypoint"


def test_the_aim_is_the_goal_on_a_clear_line_and_without_a_plan():
    clear = _plan([0, 0], [[0.5, 0.5]], [0.05], [1.0, 0.0])
    np.testing.assert_allclose(clear.aim, [1.0, 0.0])
    none = _plan([0, 0], [[1.0, 0.02]], [0.05], [1.0, 0.0])
    np.testing.assert_allclose(none.aim, [1.0, 0.0])


def test_a_wall_across_the_line_forces_two_or_more_legs_round_its_end():
    """Three obstacles in a row across the straight push: the plan goes round an end of the wall."""
    centres = [[0.5, -0.15], [0.5, 0.0], [0.5, 0.15]]
    plan = _plan([0, 0], centres, [0.06] * 3, [1.0, 0.0])
    assert int(plan.legs) >= 2
    assert abs(float(plan.subgoal[1])) > 0.15 + 0.06  # beyond the wall's end
    cost, _ = plan_numpy([0, 0], R_T, centres, [0.06] * 3, [1.0, 0.0], R_ROBOT)
    assert float(plan.cost) == pytest.approx(cost, abs=1e-5)


def test_an_unreachable_goal_gives_no_plan_and_the_goal_as_subgoal():
    """The goal inside an obstacle's inflated footprint: no leg can end there."""
    plan = _plan([0, 0], [[1.0, 0.02]], [0.05], [1.0, 0.0])
    assert int(plan.legs) == 0 and int(plan.first) == -1 and not np.isfinite(float(plan.cost))
    np.testing.assert_allclose(plan.subgoal, [1.0, 0.0])


def test_a_pinned_target_may_only_slide_off_its_obstacle():
    """The target touching an obstacle that blocks the goal: the first leg moves away from it."""
    centre, radius = np.array([0.12, 0.0]), 0.06  # 0.01 m inside the inflated disc of the target
    target, goal = np.array([0.0, 0.0]), np.array([1.0, 0.0])
    plan = _plan(target, [centre], [radius], goal)
    assert int(plan.legs) >= 2
    w = np.asarray(plan.subgoal)
    start_gap = np.linalg.norm(target - centre)
    assert float(segment_distance(jnp.asarray(target), jnp.asarray(w), jnp.asarray(centre))) >= start_gap - 1e-6


def test_an_occupied_pre_push_pose_rules_a_leg_out():
    """Straight push clear, but the robot's place behind the target is taken: another first leg."""
    target, goal = np.array([0.0, 0.0]), np.array([1.0, 0.0])
    behind = [[-0.2, 0.0]]  # where the robot would stand to push toward +x
    plan = _plan(target, behind, [0.05], goal)
    assert int(plan.first) >= 0  # not the straight push
    cost, path = plan_numpy(target, R_T, behind, [0.05], goal, R_ROBOT)
    assert float(plan.cost) == pytest.approx(cost, abs=1e-5) and len(path) >= 1


def test_a_car_lined_up_with_the_leg_fits_beside_an_obstacle_its_disc_would_hit():
    """The car's box fits beside an obstacle where its bounding disc would not.

    The obstacle stands 0.16 m to the side of the car's place behind the target: the car's box
    (half width 0.095 m) clears its 0.05 m disc, the car's bounding disc (0.178 m) does not.
    """
    target, goal = np.array([0.0, 0.0]), np.array([1.0, 0.0])
    radius = float(np.hypot(*CAR_HALF))
    beside = [[-(R_T + CAR_HALF[0] + 0.02), 0.16]]  # level with the car's centre at the pose
    boxed = _plan(target, beside, [0.05], goal, robot_half=CAR_HALF, robot_radius=radius)
    disc = _plan(target, beside, [0.05], goal, robot_radius=radius)
    assert int(boxed.legs) == 1 and int(disc.legs) != 1
    for half, plan in ((CAR_HALF, boxed), (None, disc)):
        cost, path = plan_numpy(target, R_T, beside, [0.05], goal, radius, robot_half=half)
        assert float(plan.cost) == pytest.approx(cost, abs=1e-5)


def test_the_last_plan_is_held_within_the_hold_margin():
    """An obstacle dead on the line: both ways round cost the same; the last one is kept."""
    args = ([0, 0], [[0.5, 0.0]], [0.05], [1.0, 0.0])
    best = _plan(*args)
    costs = {}
    for prev in range(24):  # every waypoint of the obstacle's rings
        p = _plan(*args, prev=prev)
        costs[prev] = int(p.first)
    mirror = [k for k, v in costs.items() if v == k and k != int(best.first)]
    assert mirror, "a second, near-equal first waypoint is held when it was the last plan's"
    far = _plan(*args, prev=6)  # the inner ring's point behind the target: far too dear
    assert int(far.first) != 6


@settings(max_examples=10, deadline=None)
@given(st.lists(st.tuples(st.floats(0.15, 0.85), st.floats(-0.3, 0.3), st.floats(0.03, 0.08)),
                min_size=1, max_size=2),
       st.floats(-0.3, 0.3))  # fmt: skip
def test_the_plan_is_the_brute_force_optimum(obstacles, goal_y):
    centres = [[x, y] for x, y, _ in obstacles]
    radii = [r for _, _, r in obstacles]
    goal = [1.0, goal_y]
    radius = float(np.hypot(*CAR_HALF))
    for half, r_robot in ((None, R_ROBOT), (CAR_HALF, radius)):  # a disc; a car lined up with the leg
        plan = _plan([0, 0], centres, radii, goal, robot_half=half, robot_radius=r_robot)
        cost, path = plan_numpy([0, 0], R_T, centres, radii, goal, r_robot, robot_half=half)
        if path is None:
            assert int(plan.legs) == 0
        else:
            assert float(plan.cost) == pytest.approx(cost, rel=1e-4, abs=1e-4)
            assert int(plan.legs) == len(path) + 1


# ----------------------------------------------------------------------------- in a planner

SCENE = {
    "version": 1, "workspace": {"x": [-1.0, 1.0], "y": [-1.0, 1.0]},
    "robot": {"kind": "pusher", "x": -0.3, "y": 0.0, "yaw": 0.0},
    "objects": [{"category": "cracker_box", "x": 0.0, "y": 0.0, "yaw": 0.0},
                {"category": "tomato_soup_can", "x": 0.3, "y": 0.0, "yaw": 0.0}],
    "target": 0, "goal": {"x": 0.6, "y": 0.0, "tolerance": 0.05},
}  # fmt: skip


@pytest.fixture(scope="module")
def scenes():
    other = {**SCENE, "objects": [SCENE["objects"][0], {**SCENE["objects"][1], "y": 0.02}]}
    return [compile_scene(Scene.from_dict(SCENE)), compile_scene(Scene.from_dict(other))]


def test_the_planner_pushes_toward_the_aim_and_keeps_the_true_goal(scenes):
    """The rmp planner with the plan: its action is rmp's toward the plan's aim; the state keeps the goal."""
    c = scenes[0]
    plain = make_planner(c, "rmp")
    planned = make_planner(c, "rmp", push_plan=True)
    state = planned.init(jax.random.PRNGKey(0), scene_params(c))
    action, state = jax.jit(planned.step)(state, observe(c))
    assert isinstance(state, PlannedState) and int(state.legs) == 2 and int(state.first) >= 0
    np.testing.assert_allclose(state.params.arrays.goal, c.arrays.goal)
    p = scene_params(c)
    p = dataclasses.replace(p, arrays=dataclasses.replace(p.arrays, goal=state_aim(c)))
    expected, _ = jax.jit(plain.step)(plain.init(jax.random.PRNGKey(0), p), observe(c))
    np.testing.assert_allclose(action, expected, atol=1e-6)


def state_aim(c):
    from rmpc_jax.planners.push_plan import scene_plan

    return scene_plan(with_push_plan(make_planner(c, "rmp")).spec, c.arrays, observe(c).qpos).aim


def test_the_step_compiles_once_with_the_plan_in_the_state(scenes):
    planner = with_push_plan(make_planner(scenes[0], "rmp"))
    assert_step_compiles_once(planner, scenes, check_state=lambda s: int(s.legs) >= 1)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ProbeState:
    """A probe planner's state: only the scene params that the push plan rewrites."""

    params: Any


def test_a_stalled_pusher_drops_the_plan_after_the_patience_once_its_target_has_moved(scenes):
    """The goal the wrapped planner sees: the plan's aim, then the true goal for good.

    A probe planner (of the pusher's spec) returns, as the first two numbers of its action,
    the goal it was given. The target does not move for longer than PATIENCE while the robot
    approaches (the plan stays), then moves 2 cm once, then stalls with the robot near it:
    after PATIENCE steps the plan is dropped, and stays dropped when the target moves again.
    """
    c = scenes[0]
    rmp_planner = make_planner(c, "rmp")

    def probe_init(key, params=None):
        return ProbeState(scene_params(c) if params is None else params)

    def probe_step(state, obs):
        return jnp.concatenate([state.params.arrays.goal, jnp.zeros(2)]), state

    probe = Planner(probe_init, probe_step, rmp_planner.spec, rmp_planner.observes)
    planned = with_push_plan(probe)
    step = jax.jit(planned.step)
    state = planned.init(jax.random.PRNGKey(0), scene_params(c))
    obs0 = observe(c)
    ix = np.asarray(planned.spec.oq())[0, :2]
    aim0 = np.asarray(state_aim(c))
    goal = np.asarray(c.arrays.goal)
    assert np.linalg.norm(aim0 - goal) > 0.05  # the can on the line: the plan aims elsewhere

    def at(dx):
        return Observation(obs0.qpos.at[ix[0]].add(dx), obs0.qvel)

    seen = []
    for t in range(2 * PATIENCE + 10):  # the robot approaching, the target still
        u, state = step(state, obs0)
        seen.append(np.asarray(u[:2]))
    assert not bool(state.dropped) and not bool(state.pushed)
    np.testing.assert_allclose(seen[-1], aim0, atol=1e-6)
    u, state = step(state, at(0.02))  # pushed 2 cm
    assert bool(state.pushed) and int(state.still) == 0
    for t in range(PATIENCE - 1):  # stalled there, the robot near
        u, state = step(state, at(0.02))
        assert not bool(state.dropped), t
        assert np.linalg.norm(np.asarray(u[:2]) - goal) > 0.05, t  # still the plan's sub-goal
    u, state = step(state, at(0.02))
    assert bool(state.dropped) and int(state.still) == PATIENCE
    np.testing.assert_allclose(np.asarray(u[:2]), goal, atol=1e-6)
    u, state = step(state, at(0.05))  # moving again: the plan stays dropped
    assert bool(state.dropped)
    np.testing.assert_allclose(np.asarray(u[:2]), goal, atol=1e-6)


def test_a_scene_without_obstacles_is_planned_for_as_it_is(scenes):
    one = {**SCENE, "objects": SCENE["objects"][:1]}
    plain = make_planner(compile_scene(Scene.from_dict(one)), "rmp")
    assert with_push_plan(plain) is plain
    # Methods that do not re-read the goal every step are built as they are.
    assert not isinstance(make_planner(scenes[0], "direct", push_plan=True).init(
        jax.random.PRNGKey(0)), PlannedState)  # fmt: skip
    with pytest.raises(ValueError, match="push_plan: must be True or False"):
        make_planner(scenes[0], "rmp", push_plan="yes")


def test_the_straight_push_is_blocked_where_an_obstacle_overlaps_the_sweep():
    """The strata of the studies: the can on the line, beside it, beyond the goal."""
    def blocked(x, y):
        objs = [SCENE["objects"][0], {**SCENE["objects"][1], "x": x, "y": y}]
        return straight_push_blocked(Scene.from_dict({**SCENE, "objects": objs}))

    assert blocked(0.3, 0.0)  # on the line
    # Across the line the box's half-width is 0.030 m and the can's radius 0.033 m: they
    # sum to 0.063 m, so 0.05 off the line overlaps and 0.08 does not, on either side.
    assert blocked(0.3, 0.05) and blocked(0.3, -0.05)
    assert not blocked(0.3, 0.08) and not blocked(0.3, -0.08)
    assert not blocked(0.8, 0.0)  # beyond the goal, past the sweep
    assert not straight_push_blocked(Scene.from_dict({**SCENE, "objects": SCENE["objects"][:1]}))
