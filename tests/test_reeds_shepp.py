"""Reeds–Shepp paths (rmpc_jax.reeds_shepp) against geometry and an independent implementation."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from rsplan import planner

from rmpc_jax import reeds_shepp as rs

R = 0.48  # the car's default turning radius (m)


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


@pytest.fixture(scope="module")
def poses():
    rng = np.random.default_rng(1)
    n = 300
    s = np.c_[rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-np.pi, np.pi, n)]
    g = np.c_[rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-np.pi, np.pi, n)]
    return s.astype(np.float32), g.astype(np.float32)


@pytest.fixture(scope="module")
def shortest(poses):
    s, g = poses
    return jax.jit(jax.vmap(rs.shortest_path, (0, 0, None)))(s, g, R)


def test_every_candidate_word_ends_at_the_goal(poses):
    s, g = poses
    cand = jax.jit(jax.vmap(rs.candidates, (0, 0, None)))(s, g, R)
    ends = jax.vmap(jax.vmap(rs.end_pose, (None, 0, None)), (0, 0, None))(s, cand, R)
    valid = np.isfinite(np.asarray(cand.length))  # (n, C)
    err = np.abs(np.asarray(ends) - g[:, None, :])
    err[..., 2] = np.abs(_wrap(err[..., 2]))
    assert valid.any(axis=1).all()  # some word always exists
    assert valid.mean() > 0.1
    assert err[valid].max() < 1e-3  # metres / rad
    # Each word's length is the sum of its segments'.
    lengths = np.abs(np.asarray(cand.lengths)).sum(-1)
    np.testing.assert_allclose(lengths[valid], np.asarray(cand.length)[valid], rtol=1e-5)


def test_shortest_is_never_longer_than_rsplan(poses, shortest):
    s, g = poses
    ref = np.array(
        [
            planner.path(tuple(map(float, a)), tuple(map(float, b)), R, 0.0, 0.01).total_length
            for a, b in zip(s, g)
        ]
    )
    ours = np.asarray(shortest.length)
    assert np.all(ours <= ref + 1e-4)
    # Where both find the same word family they agree exactly; rsplan misses some of the
    # CCCC, CCSC and CCSCC words, where ours is shorter (its paths still reach the goal).
    assert np.mean(np.abs(ours - ref) < 1e-4) > 0.5


def test_shortest_length_is_symmetric_and_above_the_distance(poses, shortest):
    s, g = poses
    back = jax.jit(jax.vmap(rs.shortest_path, (0, 0, None)))(g, s, R)
    np.testing.assert_allclose(np.asarray(back.length), np.asarray(shortest.length), atol=1e-4)
    dist = np.linalg.norm(g[:, :2] - s[:, :2], axis=1)
    assert np.all(np.asarray(shortest.length) >= dist - 1e-5)


@pytest.mark.parametrize(
    "goal, length, gear, kind",
    [
        ((0.3, 0.0, 0.0), 0.3, 1.0, 0.0),  # straight ahead
        ((-0.3, 0.0, 0.0), 0.3, -1.0, 0.0),  # straight back
        ((R, R, np.pi / 2), R * np.pi / 2, 1.0, 1.0),  # quarter circle to the left
        ((-R, R, -np.pi / 2), R * np.pi / 2, -1.0, 1.0),  # back and to the left, steered left
    ],
)
def test_analytic_paths_and_first_move(goal, length, gear, kind):
    p = rs.shortest_path(jnp.zeros(3), jnp.asarray(goal, jnp.float32), R)
    np.testing.assert_allclose(float(p.length), length, atol=1e-5)
    g, k, run = rs.first_move(p)
    assert (float(g), float(k)) == (gear, kind)
    np.testing.assert_allclose(float(run), length, atol=1e-5)


def test_first_move_stops_at_the_cusp_and_skips_short_segments():
    # Back 0.2 m, then forward 0.3 m (a cusp after 0.2 m).
    p = rs.Path(jnp.zeros(5), jnp.array([-0.2, 0.3, 0.0, 0.0, 0.0]), jnp.float32(0.5))
    assert [float(x) for x in rs.first_move(p)] == pytest.approx([-1.0, 0.0, 0.2])
    # A first segment shorter than eps is taken as done: the next one is driven.
    p = rs.Path(
        jnp.array([1.0, 0.0, 0, 0, 0]), jnp.array([-0.005, 0.3, 0, 0, 0]), jnp.float32(0.305)
    )
    assert [float(x) for x in rs.first_move(p, eps=0.01)] == pytest.approx([1.0, 0.0, 0.3])


def test_sample_poses_lie_on_the_path():
    # Quarter circle left of radius R from the origin: samples on the circle about (0, R).
    p = rs.shortest_path(jnp.zeros(3), jnp.array([R, R, np.pi / 2], jnp.float32), R)
    q = np.asarray(rs.sample_poses(jnp.zeros(3), p, R, 8))
    np.testing.assert_allclose(np.hypot(q[:, 0], q[:, 1] - R), R, atol=1e-5)
    np.testing.assert_allclose(q[:, 2], (np.arange(8) + 0.5) / 8 * np.pi / 2, atol=1e-5)


def _car(pos, yaw):
    from rmpc_jax import rmp

    return rmp.RobotState(
        jnp.asarray(pos, jnp.float32), jnp.zeros(2), jnp.float32(0.178),
        half=jnp.array([0.15, 0.095]), yaw=jnp.float32(yaw),
        turn_radius=jnp.float32(R), axle=jnp.float32(0.13),
    )  # fmt: skip


def _scene(obstacles=()):
    from rmpc_jax import rmp

    obs = np.asarray(obstacles, np.float32).reshape(-1, 3)
    return rmp.SceneState(
        target_pose=jnp.array([5.0, 5.0, 0.0]), target_shape=jnp.array([0.04, 0.04, 0.0]),
        obstacle_pose=jnp.asarray(obs), obstacle_shape=jnp.tile(jnp.array([0.03, 0.03, 0.0]), (len(obs), 1)),
        goal=jnp.array([6.0, 5.0]),
    )  # fmt: skip


def test_car_approach_drives_the_first_segment_of_the_chosen_path():
    from rmpc_jax import rmp

    w = rmp.unpack(rmp.default_weights())
    u = jnp.array([1.0, 0.0])
    p_pre = jnp.zeros(2)
    # Lined up 0.3 m behind the pose: straight ahead, at the approach speed.
    f, M, g_line = rmp.car_approach(_car((-0.3, 0.0), 0.0), _scene(), p_pre, u, 0.0, w)
    assert float(g_line) == pytest.approx(1.0)
    speed = float(w["approach_gain"] / w["approach_damping"])
    np.testing.assert_allclose(
        np.asarray(f), [float(w["approach_damping"]) * speed, 0.0], atol=1e-5
    )
    np.testing.assert_allclose(np.asarray(M), float(w["approach_scale"]) * np.eye(2), atol=1e-6)
    # 0.3 m past the pose: straight back, not lined up.
    f, _, g_line = rmp.car_approach(_car((0.3, 0.0), 0.0), _scene(), p_pre, u, 0.0, w)
    assert float(f[0]) < 0.0 and abs(float(f[1])) < 1e-5
    assert float(g_line) == 0.0
    # Lined up in position but 30 deg off the push direction, or 6 cm off the axis: not lined
    # up; the bumper's spare width (slack) widens the offset it accepts.
    assert float(rmp.car_approach(_car((-0.3, 0.0), 0.52), _scene(), p_pre, u, 0.0, w)[2]) == 0.0
    assert float(rmp.car_approach(_car((-0.3, 0.06), 0.0), _scene(), p_pre, u, 0.0, w)[2]) == 0.0
    assert float(rmp.car_approach(_car((-0.3, 0.06), 0.0), _scene(), p_pre, u, 0.05, w)[2]) == pytest.approx(1.0)
    # An obstacle on that straight line: the chosen word no longer goes straight through it.
    f, _, _ = rmp.car_approach(_car((-0.6, 0.0), 0.0), _scene([(-0.3, 0.0, 0.0)]), p_pre, u, 0.0, w)
    assert abs(float(f[1])) > 0.1 * abs(float(f[0]))


def test_car_plan_over_the_shortest_words_chooses_as_over_all(monkeypatch):
    # The approach leaf charges only the RS_WORDS shortest of the 44 words for collisions
    # (issue 34, lever 2). On cluttered states it must choose as the leaf over every word:
    # measured 99.98 % of 12,288 states of development floor scenes (docs/benchmarks.md).
    from rmpc_jax import rmp
    from rmpc_jax.rmp import car

    assert car.RS_WORDS < 44
    rng = np.random.default_rng(3)
    n, m = 1024, 3
    ang = rng.uniform(-np.pi, np.pi, n)
    dist = rng.uniform(0.2, 1.0, n)
    pos = np.c_[dist * np.cos(ang), dist * np.sin(ang)].astype(np.float32)
    yaw = rng.uniform(-np.pi, np.pi, n).astype(np.float32)
    vel = (rng.uniform(-0.5, 0.5, n)[:, None] * np.c_[np.cos(yaw), np.sin(yaw)]).astype(np.float32)
    obs = np.concatenate([rng.uniform(-0.6, 0.6, (n, m, 2)), rng.uniform(-np.pi, np.pi, (n, m, 1))], -1)
    w = rmp.unpack(rmp.default_weights())

    def plan(p, y, v, o):
        robot = rmp.RobotState(
            p, v, jnp.float32(0.178), half=jnp.array([0.15, 0.095]), yaw=y,
            turn_radius=jnp.float32(R), axle=jnp.float32(0.13),
        )  # fmt: skip
        scene = rmp.SceneState(
            target_pose=jnp.zeros(3), target_shape=jnp.array([0.04, 0.04, 0.0]),
            obstacle_pose=o, obstacle_shape=jnp.tile(jnp.array([0.05, 0.03, 0.0]), (m, 1)),
            goal=jnp.array([0.5, 0.0]),
        )  # fmt: skip
        f, _, g_line, gear = car.car_plan(robot, scene, jnp.array([-0.2, 0.0]), jnp.array([1.0, 0.0]), 0.0, w)
        return jnp.concatenate([f, g_line[None], gear[None]])

    args = (jnp.asarray(pos), jnp.asarray(yaw), jnp.asarray(vel), jnp.asarray(obs, jnp.float32))
    some = np.asarray(jax.jit(jax.vmap(plan))(*args))
    monkeypatch.setattr(car, "RS_WORDS", 44)
    every = np.asarray(jax.jit(jax.vmap(plan))(*args))
    same = np.all(np.abs(some - every) <= 1e-5 * (1.0 + np.abs(every)), axis=1)
    assert np.all(np.isfinite(some))
    assert same.mean() >= 0.99, f"{same.mean():.4f} of the states chose alike"
    # The obstacles change the choice in many of these states, so the check is not vacuous.
    far = jnp.broadcast_to(jnp.array([9.0, 9.0, 0.0]), args[3].shape)
    free = np.asarray(jax.jit(jax.vmap(plan))(*args[:3], far))
    changed = ~np.all(np.abs(free - every) <= 1e-5 * (1.0 + np.abs(every)), axis=1)
    assert changed.mean() >= 0.05, f"{changed.mean():.4f}"


def _straight(length):
    """A one-word batch (C = 1): the straight word ``length`` ahead along +x."""
    return rs.Path(jnp.zeros((1, 5)), jnp.array([[length, 0.0, 0.0, 0.0, 0.0]]), jnp.array([length]))


def test_collided_length_counts_metres_not_the_share_of_the_word():
    # An obstacle beside the first ~0.3 m of a straight drive: a 0.6 m and a 1.2 m word
    # both drive that stretch in collision, and the charge must be the same metres (a
    # share of the word would charge the short word twice the long one's, and so favour
    # longer words where every word ends in the same collision, e.g. a pre-push pose within
    # the obstacle margin).
    from rmpc_jax import rmp
    from rmpc_jax.rmp import car

    robot, start = _car((0.13, 0.0), 0.0), jnp.zeros(3)  # the rear axle at the origin
    scene = _scene([(0.2, 0.13, 0.0)])  # 3 cm obstacle 13 cm beside the path
    margin = rmp.unpack(rmp.default_weights())["obstacle_margin"]
    short, long_ = (float(car.collided_length(robot, scene, start, _straight(ell), margin)[0])
                    for ell in (0.6, 1.2))  # fmt: skip
    assert 0.1 < short < 0.5, short
    assert abs(short - long_) <= 0.08, (short, long_)  # one sample spacing of the long word
    assert short / 0.6 > 1.6 * long_ / 1.2  # the shares differ: the check is not vacuous
    # Without the obstacle nothing collides (the target is far away).
    assert float(car.collided_length(robot, _scene(), start, _straight(0.6), margin)[0]) == 0.0


def test_collided_length_changes_smoothly_as_the_car_drives():
    # The charge is what the approach's word choice compares at every control step; a jump
    # of one sample (the word's length / RS_SAMPLES) per millimetre driven makes the choice
    # flip between words (and gears) from one step to the next.
    from rmpc_jax import rmp
    from rmpc_jax.rmp import car

    scene = _scene([(0.5, 0.12, 0.0)])
    margin = rmp.unpack(rmp.default_weights())["obstacle_margin"]

    def charge(x):
        start = jnp.stack([x, 0.0, 0.0])
        robot = _car((0.0, 0.0), 0.0)
        return car.collided_length(robot, scene, start, _straight(1.0 - x), margin)[0]

    xs = jnp.arange(0.0, 0.3, 0.001)  # the car drives 0.3 m along its word, 1 mm a step
    c = np.asarray(jax.vmap(charge)(xs))
    assert c.max() - c.min() > 0.1  # the stretch in collision changes: not vacuous
    assert np.abs(np.diff(c)).max() <= 0.015, np.abs(np.diff(c)).max()
