"""A car's via pose (rmpc_jax.rmp.via): its poses, when it is taken, the route it gives, the field."""


import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jit_check import assert_step_compiles_once
from scene_dicts import make_scene

from rmpc_jax import reeds_shepp as rs
from rmpc_jax import rmp
from rmpc_jax.planners import make_planner, observe, scene_params
from rmpc_jax.planners.push_plan import PlannedState, with_push_plan
from rmpc_jax.rmp.car import car_plan, charged_words, rear_axle_pose
from rmpc_jax.rmp.tuning import VIA_REACHED
from rmpc_jax.rmp.via import NO_VIA, VIA_COST, VIA_GAIN, VIA_HOLD, via_numpy
from rmpc_jax.scene import compile_scene

R, AXLE, HALF = 0.48, 0.13, (0.15, 0.095)  # turning radius, rear axle, half extents (m)
CAN = 0.035  # the obstacles' radius (m)
W = rmp.default_weights()
_CHOOSE = jax.jit(rmp.choose_via)
WORDS = jax.jit(charged_words)  # compiled once per scene shape
SAMPLE = jax.jit(rs.sample_poses, static_argnums=3)


def CHOOSE(robot, scene_, weights, prev=None):  # noqa: N802
    """``choose_via``, jitted, the state ``prev`` always an array (one compile)."""
    return _CHOOSE(robot, scene_, weights, jnp.asarray(NO_VIA if prev is None else prev, jnp.float32))


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def car(pos, yaw):
    return rmp.RobotState(
        jnp.asarray(pos, jnp.float32), jnp.zeros(2), jnp.float32(0.178), half=jnp.array(HALF),
        yaw=jnp.float32(yaw), turn_radius=jnp.float32(R), axle=jnp.float32(AXLE),
    )  # fmt: skip


def scene(obstacles, via=None):
    """A 8 cm box at the origin, the goal 1 m along +x, cans at ``obstacles`` (x, y)."""
    obs = np.c_[np.asarray(obstacles, np.float32).reshape(-1, 2), np.zeros(len(obstacles))]
    return rmp.SceneState(
        target_pose=jnp.zeros(3), target_shape=jnp.array([0.04, 0.04, 0.0]),
        obstacle_pose=jnp.asarray(obs, jnp.float32),
        obstacle_shape=jnp.tile(jnp.array([0.0, 0.0, CAN]), (len(obstacles), 1)),
        goal=jnp.array([1.0, 0.0]), via=via,
    )  # fmt: skip


BESIDE = car((0.0, 0.45), 0.0)  # beside the box, facing along the push
CANS = [(-0.35, 0.25), (-0.3, -0.3)]  # behind the box, left and right


def test_via_poses_match_the_loops():
    staged = jnp.array([0.3, -0.2, 2.0])
    ours = np.asarray(rmp.via_poses(staged))
    ref = via_numpy(np.asarray(staged))
    np.testing.assert_allclose(ours[:, :2], ref[:, :2], atol=1e-6)
    np.testing.assert_allclose(_wrap(ours[:, 2] - ref[:, 2]), 0.0, atol=1e-6)
    # Facing poses look at the staged pose from their own distance.
    facing = ours[: len(ours) // 2]
    to_pose = np.asarray(staged[:2]) - facing[:, :2]
    np.testing.assert_allclose(_wrap(np.arctan2(to_pose[:, 1], to_pose[:, 0]) - facing[:, 2]), 0.0, atol=1e-5)


def test_a_clear_approach_takes_no_via():
    v = CHOOSE(car((-0.9, 0.0), 0.0), scene([(3.0, 3.0)]), W)
    assert not bool(v.on) and int(v.kind) == 0
    # Straight on, rear axle to the staged pose: from 0.9 + AXLE behind the box to 0.19 + AXLE
    # + stage_distance (the box's half-length and the car's, and the staging).
    assert float(v.direct) == pytest.approx(0.9 - 0.19 - 0.05, abs=1e-4)


def _poses(start, goal, scene_):
    """Poses along the cheapest charged word from ``start`` to ``goal`` (rear axle, (S, 3))."""
    words, cost = WORDS(BESIDE, scene_, start, goal, rmp.unpack(W)["obstacle_margin"])
    best = jax.tree.map(lambda x: x[int(jnp.argmin(cost))], words)
    return np.asarray(SAMPLE(start, best, R, 64)), words, cost


def _closest(poses, centres):
    """The least gap (m) between the car's footprint and the cans at ``centres`` or the box.

    The footprint: three discs of its half-width along its heading, from rear-axle ``poses``;
    the box: 8 cm at the origin.
    """
    off = np.array([AXLE - (HALF[0] - HALF[1]), AXLE, AXLE + (HALF[0] - HALF[1])])
    h = np.c_[np.cos(poses[:, 2]), np.sin(poses[:, 2])]
    discs = poses[:, None, :2] + off[None, :, None] * h[:, None, :]  # (S, 3, 2)
    cans = np.linalg.norm(discs[:, :, None, :] - np.asarray(centres)[None, None], axis=-1) - CAN
    outside = np.maximum(np.abs(discs) - 0.04, 0.0)  # to the box's faces; 0 inside
    box = np.linalg.norm(outside, axis=-1)
    return float(min(cans.min(), box.min()) - HALF[1])


def test_a_blocked_approach_goes_round_through_a_via():
    """Beside the box with cans behind it: every direct word hits a can; the via's route does not."""
    sc = scene(CANS)
    v = CHOOSE(BESIDE, sc, W)
    assert bool(v.on) and int(v.kind) == 1  # round the obstacles
    assert float(v.cost) <= float(v.direct) - VIA_GAIN
    _, start = rear_axle_pose(BESIDE)
    staged = jnp.array([-0.19 - AXLE - 0.05, 0.0, 0.0])  # the box's back face, the car's half-length, staged
    # The direct words: the ones that keep the car's footprint clear of cans and box are all
    # longer than the route through the via; the shorter ones hit something.
    words, cost = WORDS(BESIDE, sc, start, staged, rmp.unpack(W)["obstacle_margin"])
    direct = [(float(words.length[i]), _closest(np.asarray(SAMPLE(
        start, jax.tree.map(lambda x, i=i: x[i], words), R, 64)), CANS))
        for i in range(len(cost)) if np.isfinite(float(cost[i]))]  # fmt: skip
    clear = [length for length, gap in direct if gap > 0.0]
    assert len(direct) >= 4 and len(clear) < len(direct), direct
    assert min(clear, default=np.inf) > float(v.cost), direct
    # The route through the via: both legs keep the car's footprint clear of cans and box.
    leg1, _, c1 = _poses(start, v.pose, sc)
    leg2, _, c2 = _poses(v.pose, staged, sc)
    assert _closest(leg1, CANS) > 0.0 and _closest(leg2, CANS) > 0.0
    assert float(jnp.min(c1) + jnp.min(c2)) + VIA_COST == pytest.approx(float(v.cost), abs=1e-4)


def test_the_last_via_is_held_within_its_margin_until_reached():
    sc = scene(CANS)
    best = CHOOSE(BESIDE, sc, W)
    ring = rmp.via_poses(jnp.array([-0.19 - AXLE - 0.05, 0.0, 0.0]))
    routes = [CHOOSE(BESIDE, sc, W, jnp.concatenate([p, jnp.ones(1)])) for p in ring]
    held = [r for r in routes if int(r.kind) == 3]
    dropped = [r for r in routes if int(r.kind) != 3]
    # A via is kept exactly while its route costs at most VIA_HOLD more than the best other.
    assert held and dropped
    assert all(float(r.cost) <= float(best.cost) + VIA_HOLD + 1e-5 for r in held)
    assert all(int(r.kind) == 1 and np.allclose(r.pose, best.pose) for r in dropped)
    # Off, or reached: not held.
    off = CHOOSE(BESIDE, sc, W, held[0].scene_via().at[3].set(0.0))
    assert int(off.kind) == 1 and np.allclose(off.pose, best.pose)
    _, start = rear_axle_pose(BESIDE)
    at = CHOOSE(BESIDE, sc, W, jnp.concatenate([start + jnp.array([0.05, 0.0, 0.0]), jnp.ones(1)]))
    assert int(at.kind) != 3


def test_first_cusp_is_where_the_word_reverses():
    word = rs.Path(jnp.zeros(5), jnp.array([0.3, -0.2, 0.0, 0.0, 0.0]), jnp.float32(0.5))
    pose, has = rs.first_cusp(jnp.zeros(3), word, R)
    np.testing.assert_allclose(pose, [0.3, 0.0, 0.0], atol=1e-6)
    assert bool(has)
    # A left quarter turn forward, then straight back: the cusp is the arc's end.
    word = rs.Path(jnp.array([1.0, 0.0, 0, 0, 0]), jnp.array([R * np.pi / 2, -0.4, 0, 0, 0]), jnp.float32(1.0))
    pose, has = rs.first_cusp(jnp.zeros(3), word, R)
    np.testing.assert_allclose(pose, [R, R, np.pi / 2], atol=1e-5)
    assert bool(has)
    # One gear all the way: no cusp, the end.
    word = rs.Path(jnp.zeros(5), jnp.array([-0.3, -0.2, 0.0, 0.0, 0.0]), jnp.float32(0.5))
    pose, has = rs.first_cusp(jnp.zeros(3), word, R)
    np.testing.assert_allclose(pose, [-0.5, 0.0, 0.0], atol=1e-6)
    assert not bool(has)


def test_a_reversing_approach_holds_its_first_move_to_the_cusp():
    """Facing away behind the pose, the approach turns round and backs: the via is its cusp."""
    robot = car((-0.9, 0.0), np.pi)
    v = CHOOSE(robot, scene([(3.0, 3.0)]), W)
    assert bool(v.on) and int(v.kind) == 2
    _, start = rear_axle_pose(robot)
    staged = jnp.array([-0.19 - AXLE - 0.05, 0.0, 0.0])
    words, cost = WORDS(robot, scene([(3.0, 3.0)]), start, staged, rmp.unpack(W)["obstacle_margin"])
    word = jax.tree.map(lambda x: x[int(jnp.argmin(cost))], words)
    gear, _, run = rs.first_move(word)
    # The cusp lies on the word, ``run`` along it, and is where its gear changes.
    along = np.asarray(SAMPLE(start, word, R, 400))
    s = (np.arange(400) + 0.5) / 400 * float(word.length)
    k = int(np.argmin(np.abs(s - float(run))))
    np.testing.assert_allclose(np.asarray(v.pose)[:2], along[k, :2], atol=0.01)
    assert float(v.cost) == pytest.approx(float(v.direct))
    # Held next step from there on, until reached.
    assert int(CHOOSE(robot, scene([(3.0, 3.0)]), W, v.scene_via()).kind) == 3


def test_the_field_drives_to_the_via_until_within_reach():
    """With a via on, the approach leaf is the leaf toward that pose; within reach, the old one."""
    w = rmp.unpack(W)
    u = jnp.array([1.0, 0.0])
    p_pre = jnp.array([-0.19, 0.0])
    via = jnp.array([-0.7, 0.4, 0.0])
    on = jnp.concatenate([via, jnp.ones(1)])
    plan = jax.jit(car_plan)
    f_via, _, g_via, gear_via = plan(BESIDE, scene(CANS, on), p_pre, u, 0.0, w)
    # The same leaf with the pose moved so that its staged goal is the via (g_line is 0 both ways).
    p_at = via[:2] + (AXLE + w["stage_distance"]) * u
    f_ref, _, g_ref, gear_ref = plan(BESIDE, scene(CANS), p_at, u, 0.0, w)
    assert float(g_via) == 0.0 and float(g_ref) == 0.0
    np.testing.assert_allclose(f_via, f_ref, atol=1e-6)
    assert float(gear_via) == float(gear_ref)
    f_plain, _, _, _ = plan(BESIDE, scene(CANS), p_pre, u, 0.0, w)
    assert float(jnp.linalg.norm(f_via - f_plain)) > 1e-2  # the via changes the leaf
    # Off, or the car within reach of the via: the leaf without it.
    off = on.at[3].set(0.0)
    np.testing.assert_allclose(plan(BESIDE, scene(CANS, off), p_pre, u, 0.0, w)[0], f_plain, atol=0)
    _, start = rear_axle_pose(BESIDE)
    near = jnp.concatenate([start[:2] + 0.5 * VIA_REACHED, start[2:], jnp.ones(1)])
    np.testing.assert_allclose(plan(BESIDE, scene(CANS, near), p_pre, u, 0.0, w)[0], f_plain, atol=0)


# ----------------------------------------------------------------------------- in the push plan


def _car_scene(robot):
    box = {"category": "box", "size": [0.08, 0.08, 0.08], "x": 0.0, "y": 0.0}
    cans = [{"category": "tomato_soup_can", "x": x, "y": y} for x, y in CANS]
    return compile_scene(make_scene("rccar", robot, [box, *cans], goal=(1.0, 0.0),
                                    workspace=((-1.5, 1.5), (-1.0, 1.0))))  # fmt: skip


@pytest.fixture(scope="module")
def car_scenes():
    return [_car_scene((0.0, 0.45, 0.0)), _car_scene((-1.0, 0.0, 0.0))]  # beside; behind, clear


def test_the_push_plan_gives_a_car_its_via_and_compiles_once(car_scenes):
    planner = make_planner(car_scenes[0], "rmp", push_plan=True, reposition=True)
    plain = make_planner(car_scenes[0], "rmp", push_plan=True)  # reposition off: the default
    step, plain_step = jax.jit(planner.step), jax.jit(plain.step)
    vias, same = [], []
    for c in car_scenes:
        state = planner.init(jax.random.PRNGKey(0), scene_params(c))
        action, state = step(state, observe(c))
        assert isinstance(state, PlannedState)
        assert state.params.arrays.via is None  # the via is the step's, not the state's scene
        ref, _ = plain_step(plain.init(jax.random.PRNGKey(0), scene_params(c)), observe(c))
        vias.append(float(state.via[3]))
        same.append(bool(np.array_equal(np.asarray(action), np.asarray(ref))))
    assert vias == [1.0, 0.0]  # beside the box among the cans: a via; behind it: none
    assert same == [False, True]  # without a via the planner is the plan's without reposition
    assert_step_compiles_once(planner, car_scenes, check_state=lambda s: s.via.shape == (4,))
    with pytest.raises(ValueError, match="reposition: must be True or False"):
        with_push_plan(make_planner(car_scenes[0], "rmp"), reposition="yes")
    with pytest.raises(ValueError, match="reposition: only with push_plan"):
        make_planner(car_scenes[0], "rmp", reposition=True)


def test_a_pusher_gets_no_via():
    from test_push_plan import SCENE

    from rmpc_jax.scene import Scene

    c = compile_scene(Scene.from_dict(SCENE))
    planner = make_planner(c, "rmp", push_plan=True, reposition=True)
    _, state = jax.jit(planner.step)(planner.init(jax.random.PRNGKey(0), scene_params(c)), observe(c))
    np.testing.assert_array_equal(state.via, np.zeros(4))
    assert state.params.arrays.via is None


def test_the_held_move_keeps_its_gear_where_the_pose_wavers():
    """A held cusp fixes the approach's first gear while the push direction wavers.

    From one state, the push direction turned by up to 6 deg each step (as the plan's aim
    and the target's pose move it): the leaf's gear flips between steps without the via,
    and stays the gear of the held move with it.
    """
    w = rmp.unpack(W)
    robot = car((-0.3, 0.2), 0.0)  # beside the pose, facing along it: it backs out, then in
    free = scene([(3.0, 3.0)])
    v = CHOOSE(robot, free, W)
    assert int(v.kind) == 2
    held = scene([(3.0, 3.0)], v.scene_via())
    plan = jax.jit(car_plan)
    rng = np.random.default_rng(0)
    with_via, without = [], []
    for a in np.deg2rad(rng.uniform(-6.0, 6.0, 24)):
        u = jnp.array([np.cos(a), np.sin(a)], jnp.float32)
        p_pre = -0.19 * u
        with_via.append(float(plan(robot, held, p_pre, u, 0.0, w)[3]))
        without.append(float(plan(robot, free, p_pre, u, 0.0, w)[3]))
    assert len(set(without)) == 2, without  # the check is not vacuous: it flips without the via
    assert len(set(with_via)) == 1, with_via
