"""Tests of the RMPflow field: NumPy references, closed forms and closed-loop behaviour."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rmpc_jax import rmp

# float32 resolution against a float64 NumPy pinv: eps (1.2e-7) times the condition number of
# the random root metrics (asserted below 1e3), with headroom for the einsum reductions.
_RESOLVE_TOL = 2e-4
# vmap against the unbatched call: same float32 program, reductions may be reordered.
_VMAP_TOL = 1e-5
_DT = 0.02  # s, the integration step of the closed-loop checks
_RP = 0.1  # m, pusher radius in the behaviour checks

_accel = jax.jit(rmp.rmp_accel)
_resolve = jax.jit(rmp.resolve)


# --------------------------------------------------------------------------- helpers


def _np_resolve(J, f, M, Jdq):
    """Plain NumPy RMPflow resolution, float64."""
    J, f, M, Jdq = (np.asarray(x, np.float64) for x in (J, f, M, Jdq))
    A = sum(J[i].T @ M[i] @ J[i] for i in range(len(J)))
    b = sum(J[i].T @ M[i] @ (f[i] - Jdq[i]) for i in range(len(J)))
    return np.linalg.pinv(A) @ b, A


def _random_tree(rng, L, d, n):
    J = rng.normal(size=(L, d, n))
    B = rng.normal(size=(L, d, d))
    M = B @ np.swapaxes(B, 1, 2) + 0.1 * np.eye(d)[None]
    f = rng.normal(size=(L, d))
    Jdq = rng.normal(size=(L, d))
    return J, f, M, Jdq


def _clip_norm(v, max_norm):
    n = jnp.sqrt(jnp.sum(v * v) + 1e-12)
    return v * jnp.minimum(1.0, max_norm / n)


def _integrate(accel_fn, p0, steps, contact=None):
    """Double integrator from rest with the pusher's limits; optional rigid contact.

    ``contact = (pose, shape)`` pushes the point out of that footprint (at radius ``_RP``)
    and removes the inward velocity, like a fixed object would.

    Returns:
      positions (steps, 2), raw accelerations (steps, 2).
    """

    def step(carry, _):
        p, v = carry
        a = accel_fn(p, v)
        v = _clip_norm(v + _DT * _clip_norm(a, rmp.tuning.MAX_ACCEL), rmp.tuning.MAX_SPEED)
        p = p + _DT * v
        if contact is not None:
            d, g = jax.value_and_grad(rmp.footprint_sdf)(p, *contact)
            n = g / jnp.maximum(jnp.linalg.norm(g), 1e-6)
            pen = _RP - d
            vn = jnp.dot(v, n)
            p = jnp.where(pen > 0, p + pen * n, p)
            v = jnp.where((pen > 0) & (vn < 0), v - vn * n, v)
        return (p, v), (p, a)

    _, (P, A) = jax.lax.scan(step, (p0, jnp.zeros(2)), None, length=steps)
    return P, A


_DISC = np.zeros(2, np.float32)  # half extents of a disc robot (its radius is _RP)
_BUMPER = np.array([0.03, 0.10], np.float32)  # the flat pusher's half extents
_BUMPER_R = float(np.hypot(*_BUMPER))


def _robot(p, v=(0.0, 0.0)):
    return rmp.RobotState(
        jnp.asarray(p, jnp.float32),
        jnp.asarray(v, jnp.float32),
        jnp.float32(_RP),
        half=jnp.asarray(_DISC),
        yaw=jnp.float32(0.0),
    )


def _bumper(p, v=(0.0, 0.0), yaw=0.0):
    return rmp.RobotState(
        jnp.asarray(p, jnp.float32),
        jnp.asarray(v, jnp.float32),
        jnp.float32(_BUMPER_R),
        half=jnp.asarray(_BUMPER),
        yaw=jnp.float32(yaw),
    )


def _scene(target_pose, target_shape, goal, obstacle_pose=None, obstacle_shape=None):
    op = jnp.zeros((0, 3)) if obstacle_pose is None else jnp.asarray(obstacle_pose, jnp.float32)
    os_ = jnp.zeros((0, 3)) if obstacle_shape is None else jnp.asarray(obstacle_shape, jnp.float32)
    return rmp.SceneState(
        jnp.asarray(target_pose, jnp.float32),
        jnp.asarray(target_shape, jnp.float32),
        op,
        os_,
        jnp.asarray(goal, jnp.float32),
    )


def _clutter_scene():
    return _scene(
        [0.0, 0.0, 0.3],
        [0.05, 0.04, 0.0],
        [0.6, 0.2],
        [[0.35, 0.3, 0.0], [0.3, -0.25, 0.6], [-0.3, 0.25, 0.0]],
        [[0.0, 0.0, 0.05], [0.06, 0.03, 0.0], [0.0, 0.0, 0.04]],
    )


# --------------------------------------------------------------------------- resolution


@pytest.mark.parametrize("L, d, n", [(5, 2, 2), (3, 1, 2), (4, 3, 3), (6, 1, 3)])
def test_resolve_matches_numpy(L, d, n):
    rng = np.random.default_rng(L * 100 + d * 10 + n)
    for _ in range(5):
        J, f, M, Jdq = _random_tree(rng, L, d, n)
        ref, A = _np_resolve(J, f, M, Jdq)
        assert np.linalg.cond(A) < 1e3  # the tolerance assumes a well-conditioned root
        a = _resolve(*(jnp.asarray(x, jnp.float32) for x in (J, f, M, Jdq)))
        np.testing.assert_allclose(a, ref, rtol=_RESOLVE_TOL, atol=_RESOLVE_TOL * np.abs(ref).max())


def test_resolve_rank_deficient_and_zero_match_pinv():
    rng = np.random.default_rng(1)
    J, f, M, Jdq = _random_tree(rng, 1, 1, 2)  # one 1-D leaf: rank-1 root metric
    ref, _ = _np_resolve(J, f, M, Jdq)
    a = _resolve(*(jnp.asarray(x, jnp.float32) for x in (J, f, M, Jdq)))
    np.testing.assert_allclose(a, ref, rtol=_RESOLVE_TOL, atol=1e-6)
    zero = _resolve(jnp.asarray(J, jnp.float32), jnp.asarray(f, jnp.float32), jnp.zeros((1, 1, 1)))
    np.testing.assert_array_equal(zero, np.zeros(2))


def test_identity_attractor_resolves_to_its_acceleration():
    x, xd = jnp.array([0.3, -0.2]), jnp.array([0.05, 0.1])
    f, M = rmp.goal_attractor(x, xd, 1.0, 4.0, 2.0)
    a = rmp.resolve(jnp.eye(2)[None], f[None], M[None])
    np.testing.assert_allclose(a, f, rtol=1e-5, atol=1e-6)
    # Closed form of the far field: gain along -x_hat (soft-normalised), damping on xd.
    s = x / (jnp.linalg.norm(x) + jnp.log1p(jnp.exp(-20.0 * jnp.linalg.norm(x))) / 10.0)
    np.testing.assert_allclose(f, -s - 4.0 * xd, rtol=1e-5)


def test_two_equal_attractors_resolve_to_the_average():
    eye = jnp.eye(2)
    f1, f2 = jnp.array([1.0, -0.5]), jnp.array([-0.2, 0.7])
    a = rmp.resolve(jnp.stack([eye, eye]), jnp.stack([f1, f2]), jnp.stack([3.0 * eye, 3.0 * eye]))
    np.testing.assert_allclose(a, 0.5 * (f1 + f2), rtol=1e-6)
    # Mirror-image goals give equal (anisotropic) metrics: the average again.
    p, v = jnp.array([0.1, 0.05]), jnp.zeros(2)
    g1, g2 = jnp.array([0.5, 0.3]), 2.0 * p - jnp.array([0.5, 0.3])
    fa, Ma = rmp.goal_attractor(p - g1, v, 1.0, 4.0, 1.0)
    fb, Mb = rmp.goal_attractor(p - g2, v, 1.0, 4.0, 1.0)
    np.testing.assert_allclose(Ma, Mb, rtol=1e-6)
    a = rmp.resolve(jnp.stack([eye, eye]), jnp.stack([fa, fb]), jnp.stack([Ma, Mb]))
    np.testing.assert_allclose(a, 0.5 * (fa + fb), atol=1e-6)


# --------------------------------------------------------------------------- geometry


def _to_world(local, pose):
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return np.array([pose[0] + c * local[0] - s * local[1], pose[1] + s * local[0] + c * local[1]])


def test_footprint_sdf_box_analytic():
    pose, shape = np.array([0.2, -0.1, 0.5]), np.array([0.1, 0.05, 0.0])
    cases = {  # local point -> exact signed distance
        (0.3, 0.0): 0.2,
        (-0.1, 0.2): 0.15,
        (0.13, 0.09): 0.05,  # corner region: |(0.03, 0.04)|
        (-0.16, -0.13): 0.1,  # |(0.06, 0.08)|
        (0.0, 0.0): -0.05,
        (0.05, 0.01): -0.04,
        (0.1, 0.02): 0.0,
    }
    sdf = jax.jit(rmp.footprint_sdf)
    for local, want in cases.items():
        got = sdf(jnp.asarray(_to_world(local, pose), jnp.float32), pose, shape)
        np.testing.assert_allclose(got, want, atol=2e-6, err_msg=str(local))
    # On a face the gradient is the outward face normal.
    g = jax.grad(rmp.footprint_sdf)(jnp.asarray(_to_world((0.1, 0.02), pose)), pose, shape)
    np.testing.assert_allclose(g, [np.cos(0.5), np.sin(0.5)], atol=1e-6)


def test_footprint_sdf_circle_and_rounded_box_analytic():
    rng = np.random.default_rng(0)
    c, R = np.array([-0.3, 0.4]), 0.07
    pose, shape = np.array([c[0], c[1], 1.3]), np.array([0.0, 0.0, R])
    pts = c[None] + rng.normal(scale=0.1, size=(64, 2))
    got = jax.vmap(rmp.footprint_sdf, (0, None, None))(jnp.asarray(pts), pose, shape)
    np.testing.assert_allclose(got, np.linalg.norm(pts - c, axis=1) - R, atol=2e-6)
    np.testing.assert_allclose(rmp.footprint_sdf(jnp.asarray(c), pose, shape), -R, atol=1e-7)
    # Rounded box: distance to the core box minus the rounding radius.
    rb = np.array([0.05, 0.02, 0.01])
    np.testing.assert_allclose(
        rmp.footprint_sdf(jnp.array([0.08, 0.06]), np.zeros(3), rb), 0.05 - 0.01, atol=2e-6
    )
    np.testing.assert_allclose(
        rmp.footprint_sdf(jnp.array([0.0, 0.1]), np.zeros(3), rb), 0.08 - 0.01, atol=2e-6
    )


def test_support_and_ray_distance_analytic():
    shape = jnp.array([0.03, 0.10, 0.0])  # the flat bumper
    for yaw in (0.0, 0.4, -2.0):
        e1 = np.array([np.cos(yaw), np.sin(yaw)])
        e2 = np.array([-np.sin(yaw), np.cos(yaw)])
        for a in (0.0, 0.3, np.pi / 2, 2.5, -1.0):  # angle of the direction in the robot frame
            d = np.cos(a) * e1 + np.sin(a) * e2
            ca, sa = abs(np.cos(a)), abs(np.sin(a))
            want_h = 0.03 * ca + 0.10 * sa
            want_ray = min(0.03 / ca if ca > 1e-9 else np.inf, 0.10 / sa if sa > 1e-9 else np.inf)
            np.testing.assert_allclose(
                rmp.support_distance(jnp.asarray(d), shape, yaw), want_h, atol=1e-6
            )
            np.testing.assert_allclose(
                rmp.ray_distance(jnp.asarray(d), shape, yaw), want_ray, rtol=1e-5
            )
            assert rmp.ray_distance(jnp.asarray(d), shape, yaw) <= want_h + 1e-6
    # Along the axes both are the half extents; a disc reaches its radius everywhere; a
    # rounded box adds its rounding.
    x = jnp.array([1.0, 0.0])
    np.testing.assert_allclose(rmp.support_distance(x, shape, 0.0), 0.03, atol=1e-7)
    np.testing.assert_allclose(rmp.ray_distance(x, shape, np.pi / 2), 0.10, rtol=1e-6)
    diag = jnp.array([1.0, 1.0]) / np.sqrt(2.0)
    disc = jnp.array([0.0, 0.0, 0.07])
    np.testing.assert_allclose(rmp.support_distance(diag, disc, 0.3), 0.07, atol=1e-7)
    np.testing.assert_allclose(rmp.ray_distance(diag, disc, 0.3), 0.07, atol=1e-7)
    rb = jnp.array([0.05, 0.02, 0.01])
    np.testing.assert_allclose(
        rmp.support_distance(diag, rb, 0.0), 0.07 / np.sqrt(2.0) + 0.01, atol=1e-7
    )


def test_robot_footprint_is_a_box_or_a_disc():
    pose, shape = rmp.robot_footprint(_bumper([0.1, -0.2], yaw=0.5))
    np.testing.assert_allclose(pose, [0.1, -0.2, 0.5], atol=1e-7)
    np.testing.assert_allclose(shape, [0.03, 0.10, 0.0], atol=1e-6)  # rounding 0: the box
    _, shape = rmp.robot_footprint(_robot([0.0, 0.0]))
    np.testing.assert_allclose(shape, [0.0, 0.0, _RP], atol=1e-7)
    _, shape = rmp.robot_footprint(rmp.RobotState(jnp.zeros(2), jnp.zeros(2), jnp.float32(_RP)))
    np.testing.assert_allclose(shape, [0.0, 0.0, _RP], atol=1e-7)  # half = None: a disc


# T log 2 of the soft maximum in footprint_distance: its largest underestimate.
_SMAX_SLACK = rmp.tuning.SMAX_T * np.log(2.0) + 1e-6


def test_footprint_distance_analytic_and_conservative():
    bumper = jnp.array([0.03, 0.10, 0.0])
    sugar = jnp.array([0.0445, 0.019, 0.0])
    dist = jax.jit(rmp.footprint_distance)
    # Face contact behind the sugar box reads 0 (the disc of the bounding radius read -0.074).
    # Both bounds are exact while the bumper's centre is behind the face, and one of them
    # beyond it (where the soft maximum may read up to its slack low).
    for y, slack in ((0.0, 0.0), (0.015, 0.0), (-0.08, _SMAX_SLACK)):
        d = float(dist(jnp.array([-0.0745, y, 0.0]), bumper, jnp.zeros(3), sugar))
        assert -slack - 1e-6 <= d <= 1e-6, (y, d)
    # 2 cm behind, and beside it (the long side of the bumper faces the box's long side).
    d = dist(jnp.array([-0.0945, 0.0, 0.0]), bumper, jnp.zeros(3), sugar)
    np.testing.assert_allclose(d, 0.02, atol=1e-6)
    d = dist(jnp.array([0.0, 0.16, 0.0]), bumper, jnp.zeros(3), sugar)
    np.testing.assert_allclose(d, 0.16 - 0.10 - 0.019, atol=1e-6)
    # Against a can it is exact up to the soft maximum's slack: bumper face to can.
    can = jnp.array([0.0, 0.0, 0.033])
    for y in (0.0, 0.05, 0.09):
        d = float(dist(jnp.array([-0.1, y, 0.0]), bumper, jnp.zeros(3), can))
        assert 0.1 - 0.03 - 0.033 - _SMAX_SLACK <= d <= 0.1 - 0.03 - 0.033 + 1e-6, y
    # Conservative: never above the true distance, sampled densely on both boundaries.
    rng = np.random.default_rng(4)
    for _ in range(20):
        pa = np.array([*rng.uniform(-0.3, 0.3, 2), rng.uniform(-3, 3)])
        pb = np.array([0.0, 0.0, rng.uniform(-3, 3)])
        sa = np.array([*rng.choice([0.0, 0.03, 0.06], 2), rng.choice([0.0, 0.02])])
        sb = np.array([*rng.choice([0.0, 0.04, 0.08], 2), rng.choice([0.0, 0.01, 0.03])])
        d = float(dist(*(jnp.asarray(x, jnp.float32) for x in (pa, sa, pb, sb))))
        assert d <= _true_distance(pa, sa, pb, sb) + 1e-5, (pa, sa, pb, sb)


def _boundary(pose, shape, n=400):
    """Points (n, 2) on a rounded-box boundary: the core box's boundary, pushed out by r."""
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    d = np.stack([np.cos(t), np.sin(t)], 1)
    hx, hy, r = shape
    scale = np.minimum(
        hx / np.maximum(np.abs(d[:, 0]), 1e-9), hy / np.maximum(np.abs(d[:, 1]), 1e-9)
    )
    pts = d * scale[:, None]
    if r > 0:  # the rounded boundary: every core point grown by r in every direction
        pts = (pts[::4, None, :] + r * d[None, ::4]).reshape(-1, 2)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return pose[:2] + pts @ np.array([[c, s], [-s, c]])


def _true_distance(pa, sa, pb, sb):
    """Brute-force distance between two rounded boxes (>= 0 when apart; -inf overlapping)."""
    a, b = _boundary(pa, sa), _boundary(pb, sb)
    sdf = jax.vmap(rmp.footprint_sdf, (0, None, None))
    inside = np.any(np.asarray(sdf(jnp.asarray(a), pb, sb)) < 0) or np.any(
        np.asarray(sdf(jnp.asarray(b), pa, sa)) < 0
    )
    if inside:
        return np.inf  # overlapping: any negative reading is fine, skip the bound
    return float(np.asarray(sdf(jnp.asarray(a), pb, sb)).min())


_coord = st.floats(-0.3, 0.3, allow_nan=False)
_half = st.sampled_from([0.0, 0.03, 0.05, 0.1])


@settings(max_examples=200, deadline=None, derandomize=True)
@given(
    x=st.one_of(_coord, st.sampled_from([0.0, 0.05, -0.05, 0.1])),
    y=st.one_of(_coord, st.sampled_from([0.0, 0.05, -0.05, 0.03])),
    hx=_half,
    hy=_half,
    r=st.sampled_from([0.0, 0.02, 0.05]),
    yaw=st.sampled_from([0.0, 0.7, -2.0]),
)
def test_footprint_sdf_gradient_safe(x, y, hx, hy, r, yaw):
    # Points on the centre, faces and corners are among the sampled values (yaw = 0).
    d, g, curv = _sdf_jet_jit(jnp.array([x, y]), jnp.array([0.0, 0.0, yaw]), jnp.array([hx, hy, r]))
    assert np.isfinite(d) and np.all(np.isfinite(g)) and np.isfinite(curv)
    assert np.linalg.norm(g) <= 1.0 + 1e-5
    if d > 0.0:  # outside, the distance is exact, so its gradient has unit length
        np.testing.assert_allclose(np.linalg.norm(g), 1.0, atol=1e-5)


@jax.jit
def _sdf_jet_jit(p, pose, shape):
    d, g, _, curv = rmp.sdf_jet(p, jnp.array([0.3, -0.2]), pose, shape)
    return d, g, curv


@settings(max_examples=100, deadline=None, derandomize=True)
@given(
    d=st.one_of(st.sampled_from([0.0, -0.0, -1.0, -1e6, 1e-30, 1e6]), st.floats(-1, 1)),
    dd=st.one_of(st.sampled_from([0.0, -1e3, 1e3]), st.floats(-2, 2)),
)
def test_distance_avoidance_finite_and_bounded(d, dd):
    f, m = _avoid_jit(jnp.float32(d), jnp.float32(dd))
    assert np.isfinite(f) and np.isfinite(m)
    assert 0.0 <= m <= 50.0  # scale 1: the clamp caps the metric at (1 - zmin)^2 / zmin
    if dd > 0.011:
        assert m == 0.0  # zero when moving away


_avoid_jit = jax.jit(lambda d, dd: rmp.distance_avoidance(d, dd, 1.0, 2.0, 10.0, 0.15))


def test_distance_avoidance_grows_as_distance_shrinks():
    d = jnp.linspace(0.0, 0.2, 41)
    _, m = jax.vmap(rmp.distance_avoidance, (0, None, None, None, None, None))(
        d, -0.05, 1.0, 2.0, 10.0, 0.15
    )
    m = np.asarray(m)
    assert np.all(np.diff(m) <= 0.0) and m[0] > 10.0 * m[20] > 0.0 and m[-1] == 0.0


# --------------------------------------------------------------------------- behaviour


_nav_rollout = jax.jit(
    lambda p0, goal, op, os_, w: _integrate(
        lambda p, v: rmp.navigation_accel(_robot_traced(p, v), goal, op, os_, w), p0, 500
    )
)


def _robot_traced(p, v):
    return rmp.RobotState(p, v, jnp.float32(_RP), half=jnp.asarray(_DISC), yaw=jnp.float32(0.0))


def _clearance(P, op, os_):
    sdf = jax.vmap(jax.vmap(rmp.footprint_sdf, (None, 0, 0)), (0, None, None))
    return np.asarray(sdf(jnp.asarray(P), op, os_)).min(axis=1) - _RP  # (T,)


def test_attractor_reaches_goal_within_1cm():
    goal = jnp.array([0.8, 0.3])
    P, A = _nav_rollout(
        jnp.zeros(2), goal, jnp.zeros((0, 3)), jnp.zeros((0, 3)), rmp.default_weights()
    )
    assert np.linalg.norm(np.asarray(P[-1]) - np.asarray(goal)) < 0.01
    assert np.abs(np.asarray(A)).max() < 3.0  # natural magnitudes fit the pusher's limits


@pytest.mark.parametrize(
    "pose, shape",
    [
        ([0.4, 0.15, 0.0], [0.0, 0.0, 0.06]),  # a can centred on the straight line
        ([0.393, 0.169, 0.36 + np.pi / 4], [0.05, 0.05, 0.0]),  # a box, corner first, 2 cm off
    ],
)
def test_obstacle_on_the_line_is_avoided(pose, shape):
    # A flat face exactly normal to the line would be a local minimum, as for any potential
    # field; this checks the generic case, where the robot slides round.
    goal = jnp.array([0.8, 0.3])
    op, os_ = jnp.array([pose], jnp.float32), jnp.array([shape], jnp.float32)
    P, _ = _nav_rollout(jnp.zeros(2), goal, op, os_, rmp.default_weights())
    assert np.linalg.norm(np.asarray(P[-1]) - np.asarray(goal)) < 0.01
    assert _clearance(P, op, os_).min() > 0.0


def test_many_obstacles_stay_finite_and_clear():
    # 20 obstacles at least 0.3 m apart, so every gap (>= 0.23 m) is wider than the pusher
    # (0.2 m): opposing 1-D avoidance leaves cannot block motion along a narrower gap.
    rng = np.random.default_rng(3)
    centres = []
    while len(centres) < 20:
        c = rng.uniform([-0.3, -0.8], [1.5, 0.8])
        free = np.linalg.norm(c) > 0.25 and np.linalg.norm(c - [1.0, 0.0]) > 0.2
        if free and all(np.linalg.norm(c - q) > 0.3 for q in centres):
            centres.append(c)
    op = jnp.asarray(np.concatenate([centres, rng.uniform(-3, 3, (20, 1))], 1), jnp.float32)
    os_ = jnp.asarray(np.tile([0.03, 0.02, 0.0], (20, 1)), jnp.float32)
    P, A = _nav_rollout(jnp.zeros(2), jnp.array([1.0, 0.0]), op, os_, rmp.default_weights())
    assert np.all(np.isfinite(np.asarray(P))) and np.all(np.isfinite(np.asarray(A)))
    assert _clearance(P, op, os_).min() > 0.0
    assert np.linalg.norm(np.asarray(P[-1]) - [1.0, 0.0]) < 0.01


def _push_scenes():
    """A square box with the goal along +x, and a can with a rotated goal direction."""
    return [
        ([0.0, 0.0, 0.0], [0.05, 0.05, 0.0], [0.6, 0.0]),
        ([0.3, -0.2, 1.0], [0.0, 0.0, 0.04], [0.3 + 0.7 * np.cos(2.2), -0.2 + 0.7 * np.sin(2.2)]),
    ]


_PUSH_STARTS = np.array([[0.4, 0.0], [0.0, 0.35], [0.0, -0.35], [-0.4, 0.03], [0.3, -0.25]])


@pytest.fixture(scope="module")
def push_rollouts():
    """Trajectories (scene, start) in the target frame, target held fixed."""
    scenes = [_scene(*s) for s in _push_scenes()]
    stacked = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *scenes)
    w = rmp.default_weights()

    def one(scene, start_local):
        c = scene.target_pose[:2]
        u = rmp.push_frame(scene)
        R = jnp.stack([u, jnp.stack([-u[1], u[0]])], axis=1)  # local -> world
        fn = lambda p, v: rmp.rmp_accel(_robot_traced(p, v), scene, w)
        P, A = _integrate(fn, c + R @ start_local, 600, (scene.target_pose, scene.target_shape))
        clear = jax.vmap(rmp.footprint_sdf, (0, None, None))(
            P, scene.target_pose, scene.target_shape
        )
        return (P - c[None]) @ R, A @ R, clear - _RP

    run = jax.jit(jax.vmap(jax.vmap(one, (None, 0)), (0, None)))
    out = run(stacked, jnp.asarray(_PUSH_STARTS, jnp.float32))
    h = np.array([0.05, 0.04])  # m / 2 of each scene's target
    return tuple(np.asarray(x) for x in out) + (h,)


def test_push_field_goes_round_the_target_and_pushes(push_rollouts):
    P, A, clear, h = push_rollouts  # (S, starts, T, 2), (S, starts, T, 2), (S, starts, T)
    for s in range(P.shape[0]):
        for k, start in enumerate(_PUSH_STARTS):
            p, a, c = P[s, k], A[s, k], clear[s, k]
            where = f"scene {s}, start {start}"
            angle = np.degrees(np.arctan2(np.abs(p[:, 1]), -p[:, 0]))
            assert np.all(c[angle > 20.0] > 0.0), where  # no contact outside the push cone
            x, y = p[-1]
            assert x < 0.0 and abs(y) < 0.01, where  # behind the target, on the push axis
            assert abs(np.hypot(x, y) - (h[s] + _RP)) < 0.01, where  # at the push position
            assert a[-1, 0] > 0.5 and abs(a[-1, 1]) < 0.2 * a[-1, 0], where  # and it pushes


def test_push_field_closed_form():
    # With a_i = 1: fixed points at (+-h, 0), backward flow on the sides, runaway in front.
    a, h = jnp.ones(4), 0.05
    for fixed in ([-h, 0.0], [h, 0.0]):
        np.testing.assert_allclose(rmp.push_field(jnp.array(fixed), h, a), 0.0, atol=1e-6)
    side = rmp.push_field(jnp.array([0.0, 0.2]), h, a)
    assert side[0] < 0 and side[1] == 0
    front = rmp.push_field(jnp.array([0.2, 0.01]), h, a)
    assert front[0] > 0 and front[1] > 0
    behind = rmp.push_field(jnp.array([-0.2, 0.05]), h, a)
    assert behind[0] > 0 and behind[1] < 0
    contact = rmp.push_field(jnp.array([-(h + _RP), 0.0]), h, a)
    np.testing.assert_allclose(contact, [((h + _RP) ** 2 - h**2) / h**2, 0.0], rtol=1e-6)


# --------------------------------------------------------------------------- contracts


def _random_states(rng, n):
    """Random robots and cluttered scenes (M = 3), plus hand-made degenerate cases."""
    pos = rng.uniform(-0.5, 0.5, (n, 2))
    vel = rng.uniform(-1.0, 1.0, (n, 2))
    tpose = np.concatenate([rng.uniform(-0.2, 0.2, (n, 2)), rng.uniform(-3, 3, (n, 1))], 1)
    tshape = rng.choice([[0.05, 0.04, 0.0], [0.0, 0.0, 0.05], [0.03, 0.03, 0.01]], n)
    opose = np.concatenate([rng.uniform(-0.5, 0.5, (n, 3, 2)), rng.uniform(-3, 3, (n, 3, 1))], 2)
    oshape = rng.choice([[0.05, 0.03, 0.0], [0.0, 0.0, 0.04], [0.0, 0.0, 0.0]], (n, 3))
    goal = rng.uniform(-0.8, 0.8, (n, 2))
    # Degenerate cases: robot on a target/obstacle centre, on the distance-0 shell, on the
    # goal, at rest; target on the goal; obstacle on the target.
    pos[0] = tpose[0, :2]
    pos[1] = opose[1, 0, :2]
    oshape[2, 0] = [0.0, 0.0, 0.05]
    pos[2] = opose[2, 0, :2] + [0.05 + _RP + 0.03, 0.0]  # obstacle distance - margin = 0
    tshape[3] = [0.0, 0.0, 0.05]
    pos[3] = tpose[3, :2] + [0.0, 0.05 + _RP + 0.02]  # target distance - margin = 0
    goal[4] = tpose[4, :2]
    pos[5], vel[5] = goal[5], 0.0
    opose[6, 0] = tpose[6]
    vel[7] = 0.0
    pos[7] = tpose[7, :2]
    # Robots 0-7 (the degenerate cases) are discs of radius _RP; the rest alternate between
    # discs and the flat bumper at random yaws.
    bumper = (np.arange(n) >= 8) & (np.arange(n) % 2 == 0)
    half = np.where(bumper[:, None], _BUMPER[None], _DISC[None])
    radius = np.where(bumper, _BUMPER_R, _RP)
    yaw = np.where(bumper, rng.uniform(-3, 3, n), 0.0)
    return (
        rmp.RobotState(
            jnp.asarray(pos, jnp.float32),
            jnp.asarray(vel, jnp.float32),
            jnp.asarray(radius, jnp.float32),
            half=jnp.asarray(half, jnp.float32),
            yaw=jnp.asarray(yaw, jnp.float32),
        ),
        rmp.SceneState(
            *(jnp.asarray(x, jnp.float32) for x in (tpose, tshape, opose, oshape, goal))
        ),
    )


def test_random_and_degenerate_states_are_finite():
    rng = np.random.default_rng(7)
    n = 2048
    # Each state twice: once with sampled weights, once with the defaults.
    robots, scenes = jax.tree_util.tree_map(
        lambda x: jnp.concatenate([x, x]), _random_states(rng, n // 2)
    )
    W = rmp.sample_weights(jax.random.key(0), n).at[n // 2 :].set(rmp.default_weights())
    a = jax.jit(jax.vmap(rmp.rmp_accel))(robots, scenes, W)
    assert a.shape == (n, 2) and np.all(np.isfinite(np.asarray(a)))


def test_vmap_over_1024_weights_matches_loop():
    scene = _clutter_scene()
    robot = _robot([-0.2, 0.1], [0.1, -0.05])
    W = rmp.sample_weights(jax.random.key(42), 1024)
    batched = jax.jit(jax.vmap(rmp.rmp_accel, (None, None, 0)))(robot, scene, W)
    assert batched.shape == (1024, 2)
    for k in range(16):
        one = _accel(robot, scene, W[k])
        np.testing.assert_allclose(batched[k], one, rtol=_VMAP_TOL, atol=_VMAP_TOL)


def test_vmap_over_scenes_and_weights_without_recompiling():
    scenes = [
        _clutter_scene(),
        _scene(
            [0.1, 0.2, 1.0],
            [0.0, 0.0, 0.04],
            [-0.5, 0.4],
            [[0.5, 0.5, 0.0], [0.0, -0.4, 0.2], [-0.4, 0.0, 1.0]],
            [[0.05, 0.05, 0.0]] * 3,
        ),
    ]
    stacked = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *scenes)
    robot = _robot([0.25, -0.1], [0.0, 0.1])
    W = rmp.sample_weights(jax.random.key(1), 8)
    f = jax.jit(jax.vmap(jax.vmap(rmp.rmp_accel, (None, None, 0)), (None, 0, None)))
    out = f(robot, stacked, W)  # (S, K, 2)
    assert out.shape == (2, 8, 2)
    np.testing.assert_allclose(
        out[1, 3], _accel(robot, scenes[1], W[3]), rtol=_VMAP_TOL, atol=_VMAP_TOL
    )
    compiled = _accel._cache_size()  # the call above compiled this shape at most once
    for scene in scenes:
        for w in (rmp.default_weights(), W[0], W[5]):
            _accel(robot, scene, w)
    assert _accel._cache_size() == compiled


def test_empty_obstacles_equal_far_obstacles():
    base = _scene([0.0, 0.0, 0.0], [0.05, 0.05, 0.0], [0.6, 0.0])
    far = _scene(
        [0.0, 0.0, 0.0], [0.05, 0.05, 0.0], [0.6, 0.0], [[5.0, 5.0, 0.0]], [[0.05, 0.05, 0.0]]
    )
    robot = _robot([0.2, 0.15], [0.05, 0.0])
    np.testing.assert_allclose(
        _accel(robot, base, rmp.default_weights()),
        _accel(robot, far, rmp.default_weights()),
        atol=1e-7,
    )


def test_weights_layout_and_sampling():
    W = rmp.NUM_WEIGHTS
    assert len(rmp.WEIGHT_NAMES) == len(set(rmp.WEIGHT_NAMES)) == W
    assert rmp.DEFAULT_RANGES.shape == (W, 2) and len(rmp.LOG_UNIFORM) == W
    d = np.asarray(rmp.default_weights())
    lo, hi = rmp.DEFAULT_RANGES[:, 0], rmp.DEFAULT_RANGES[:, 1]
    assert np.all(lo <= d) and np.all(d <= hi)
    assert np.all(lo[np.array(rmp.LOG_UNIFORM)] > 0)
    s = np.asarray(rmp.sample_weights(jax.random.key(5), 4096))
    assert s.shape == (4096, W) and np.all(s >= lo - 1e-6) and np.all(s <= hi * (1 + 1e-6))
    np.testing.assert_array_equal(s, rmp.sample_weights(jax.random.key(5), 4096))  # seeded
    log = np.array(rmp.LOG_UNIFORM)
    # Log-uniform: the median sits at the geometric mean of the range; uniform: arithmetic.
    # The sample median of 4096 uniform draws has sd (hi - lo) / 128; allow ~3 sd.
    np.testing.assert_allclose(np.median(s[:, log], 0), np.sqrt(lo[log] * hi[log]), rtol=0.1)
    lin_median = np.median(s[:, ~log], 0)
    assert np.all(np.abs(lin_median - 0.5 * (lo + hi)[~log]) <= 0.025 * (hi - lo)[~log])
    with_default = rmp.sample_weights(jax.random.key(5), 3, include_default=True)
    np.testing.assert_array_equal(with_default[0], d)
    with pytest.raises(ValueError, match="ranges"):
        rmp.sample_weights(jax.random.key(0), 2, ranges=np.zeros((3, 2)))
    with pytest.raises(ValueError, match="WEIGHT_NAMES"):
        rmp.rmp_accel(_robot([0.0, 0.0]), _clutter_scene(), jnp.zeros(3))


def test_weight_streams_keep_the_earlier_weights_draws():
    """Each STREAMS group draws from its own key: appending weights leaves the first draws."""
    assert sum(rmp.STREAMS) == rmp.NUM_WEIGHTS
    key = jax.random.key(7)
    n0 = rmp.STREAMS[0]
    for normal, draw in ((False, jax.random.uniform), (True, jax.random.normal)):
        t = np.asarray(rmp.weight_noise(key, 64, normal=normal))
        assert t.shape == (64, rmp.NUM_WEIGHTS)
        # The first group is the draw of the key itself, as before the later weights existed.
        np.testing.assert_array_equal(t[:, :n0], draw(key, (64, n0), jnp.float32))
        # Stream i > 0 draws from fold_in(key, STREAM_TAG + i), whatever comes after it.
        start = n0
        for i, n in enumerate(rmp.STREAMS[1:], 1):
            later = np.asarray(draw(jax.random.fold_in(key, rmp.STREAM_TAG + i), (64, n)))
            np.testing.assert_array_equal(t[:, start:start + n], later)
            start += n
    # sample_weights maps those draws: the first group's weights are independent of the rest.
    s = np.asarray(rmp.sample_weights(key, 64))
    lo, hi = rmp.DEFAULT_RANGES[:n0, 0], rmp.DEFAULT_RANGES[:n0, 1]
    u = np.asarray(jax.random.uniform(key, (64, n0), jnp.float32))
    log = np.array(rmp.LOG_UNIFORM[:n0])
    llo, lhi = np.log(np.where(log, lo, 1.0)), np.log(np.where(log, hi, 1.0))
    want = np.where(log, np.exp(llo + u * (lhi - llo)), lo + u * (hi - lo))
    np.testing.assert_allclose(s[:, :n0], want, rtol=2e-6, atol=1e-7)
    # stage_distance is pinned by default and sampled over STAGE_RANGE when asked.
    i = rmp.WEIGHT_NAMES.index("stage_distance")
    assert np.all(s[:, i] == rmp.default_weights()[i])
    ranges = np.array(rmp.DEFAULT_RANGES)
    ranges[i] = rmp.STAGE_RANGE
    staged = np.asarray(rmp.sample_weights(key, 64, ranges))
    np.testing.assert_array_equal(staged[:, :n0], s[:, :n0])
    assert rmp.STAGE_RANGE[0] <= staged[:, i].min() < staged[:, i].max() <= rmp.STAGE_RANGE[1]


def test_stage_distance_moves_only_the_cars_approach():
    """stage_distance is read by the car's pose approach alone: the pusher's field ignores it."""
    i = rmp.WEIGHT_NAMES.index("stage_distance")
    w0 = rmp.default_weights()
    w1 = w0.at[i].set(0.2)
    robot, scene = _robot([-0.3, 0.1]), _clutter_scene()
    np.testing.assert_array_equal(rmp.rmp_accel(robot, scene, w0), rmp.rmp_accel(robot, scene, w1))


# --------------------------------------------------------------------------- detour


def _detour_scene(obstacle_xy, goal=(1.0, 0.0)):
    # A can target (R 0.04) at the origin, a can obstacle (R 0.03): disc radius 0.04 + 0.03 + m.
    return _scene(
        [0.0, 0.0, 0.0], [0.0, 0.0, 0.04], goal, [[*obstacle_xy, 0.0]], [[0.0, 0.0, 0.03]]
    )


def _angle(u):
    return float(np.degrees(np.arctan2(u[1], u[0])))


def test_push_direction_follows_the_tangent_round_a_blocking_obstacle():
    margin, R = 0.04, 0.11
    push = jax.jit(rmp.push_direction)
    # Obstacle 3 cm left of the line at 0.5 m: tangents at alpha +- beta.
    alpha, beta = np.arctan2(0.03, 0.5), np.arcsin(R / np.hypot(0.5, 0.03))
    scene = _detour_scene([0.5, 0.03])
    right = push(scene, 0.04, margin, 1.0, 0.0)  # the shorter way: away from the obstacle
    np.testing.assert_allclose(_angle(right), np.degrees(alpha - beta), atol=1e-3)
    np.testing.assert_allclose(np.linalg.norm(right), 1.0, atol=1e-6)
    left = push(scene, 0.04, margin, 1.0, 1.0)  # side bias +1: always left
    np.testing.assert_allclose(_angle(left), np.degrees(alpha + beta), atol=1e-3)
    half = push(scene, 0.04, margin, 0.5, 0.0)  # gain scales the turn
    np.testing.assert_allclose(_angle(half), 0.5 * np.degrees(alpha - beta), atol=1e-3)
    # The turn is capped where a flat pusher could no longer drag the target along.
    near = push(_detour_scene([0.15, 0.0]), 0.04, margin, 1.0, -1.0)
    np.testing.assert_allclose(_angle(near), -np.degrees(rmp.tuning.DETOUR_MAX), atol=1e-3)


@pytest.mark.parametrize(
    "obstacle_xy, gain",
    [
        ([0.5, 0.3], 1.0),  # well off the line
        ([1.3, 0.0], 1.0),  # beyond the goal
        ([-0.3, 0.0], 1.0),  # behind the target
        ([1.02, 0.0], 1.0),  # sits on the goal: no detour can end there
        ([0.5, 0.0], 0.0),  # blocking, but the detour is switched off
    ],
)
def test_push_direction_is_the_goal_direction_when_nothing_blocks(obstacle_xy, gain):
    u = rmp.push_direction(_detour_scene(obstacle_xy), 0.04, 0.04, gain, 0.0)
    np.testing.assert_allclose(u, [1.0, 0.0], atol=1e-6)


# --------------------------------------------------------------------------- fixed faces

_L = np.radians(15.0)


def _dir(deg):
    return jnp.array([np.cos(np.radians(deg)), np.sin(np.radians(deg))], jnp.float32)


@pytest.mark.parametrize(
    "u_deg, yaw_deg, want",
    [
        (10.0, 0.0, 10.0),  # within the limit of a face normal: unchanged
        (30.0, 0.0, 15.0),  # nearest face 0: turned by at most the limit
        (60.0, 0.0, 75.0),  # nearest face 90
        (-160.0, 0.0, -165.0),  # face 180
        (70.0, 30.0, 45.0),  # faces follow the robot's yaw: 30 + 15
    ],
)
def test_snap_direction_nearest_face(u_deg, yaw_deg, want):
    got = rmp.snap_direction(_dir(u_deg), jnp.float32(np.radians(yaw_deg)), _L)
    np.testing.assert_allclose(_angle(got), want, atol=1e-3)


def test_snap_direction_keeps_the_face_looking_at_the_object():
    # u at 60 deg is nearer face 90, but the robot is behind the object (facing +x): face 0
    # is kept up to 45 + 20 deg, beyond it the nearer face takes over.
    behind = jnp.array([1.0, 0.0])
    snap = lambda deg: _angle(rmp.snap_direction(_dir(deg), jnp.float32(0.0), _L, behind))  # noqa: E731
    assert snap(60.0) == pytest.approx(15.0, abs=1e-3)
    assert snap(70.0) == pytest.approx(75.0, abs=1e-3)
    # Facing -x (face 180) with u at -160 deg: the angle is wrapped, not 340 deg off.
    back = rmp.snap_direction(_dir(-160.0), jnp.float32(0.0), _L, jnp.array([-1.0, 0.0]))
    assert _angle(back) == pytest.approx(-165.0, abs=1e-3)


@pytest.mark.parametrize(
    "u_deg, facing_deg, want",
    [
        (10.0, 0.0, 10.0),  # tangent within the face's range: follow it
        (-10.0, 0.0, 0.0),  # less turn needed than the face gives: push along its normal
        (30.0, 0.0, 90.0),  # more than the limit: side-step with the next face
        (30.0, 90.0, 90.0),  # side-stepping: go on while the tangent is above face 0
        (-5.0, 90.0, -5.0),  # tangent back at face 0: it takes over
    ],
)
def test_snap_direction_detour_is_one_sided(u_deg, facing_deg, want):
    # A left turn (turn > 0): the push may turn further left than the tangent, never less.
    got = rmp.snap_direction(
        _dir(u_deg), jnp.float32(0.0), _L, _dir(facing_deg), jnp.float32(0.3)
    )
    np.testing.assert_allclose(_angle(got), want, atol=1e-3)
    mirrored = rmp.snap_direction(
        _dir(-u_deg), jnp.float32(0.0), _L, _dir(-facing_deg), jnp.float32(-0.3)
    )
    np.testing.assert_allclose(_angle(mirrored), -want, atol=1e-3)
