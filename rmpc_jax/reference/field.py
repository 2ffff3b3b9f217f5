"""The reference field: a float64 NumPy port of :func:`rmpc_jax.rmp.rmp_accel`, leaf by leaf.

Same leaves, same gates, weights read by name from :data:`rmpc_jax.rmp.WEIGHT_NAMES` and
every constant read from the field's public tuning constants (:mod:`rmpc_jax.rmp.tuning`),
so that the port cannot drift. Shapes: M obstacles, W weights.
"""

from __future__ import annotations

import math

import numpy as np

from rmpc_jax import rmp
from rmpc_jax.reference.geometry import (
    axes,
    pair_jet,
    perp,
    ray_distance,
    robot_footprint,
    safe_norm,
    smoothstep,
    soft_normalize,
    support_distance,
)

_GOAL_FALLBACK = np.asarray(rmp.tuning.GOAL_FALLBACK, np.float64)
_INDEX = {name: i for i, name in enumerate(rmp.WEIGHT_NAMES)}


def goal_attractor(x, xd, gain, damping, scale):
    """NumPy :func:`rmpc_jax.rmp.goal_attractor`: ``f (2,), M (2, 2)``."""
    s = soft_normalize(x, rmp.tuning.ATTRACTOR_SOFTNESS)
    f = -gain * s - damping * xd
    b = math.exp(-float(x @ x) / (2.0 * rmp.tuning.ATTRACTOR_SIGMA**2))
    M = scale * ((1.0 - b) * np.outer(s, s) + (b + rmp.tuning.METRIC_FLOOR) * np.eye(2))
    return f, M


def distance_avoidance(d, dd, scale, gain, damping, reach):
    """NumPy :func:`rmpc_jax.rmp.distance_avoidance`: ``f (), m ()``."""
    z = max(d / reach, rmp.tuning.AVOID_ZMIN)
    near = max(1.0 - z, 0.0)
    w = near * near / z
    u = smoothstep((rmp.tuning.V_OFF - dd) / (rmp.tuning.V_OFF + rmp.tuning.V_APPROACH))
    f = gain * near * near - damping * near * min(dd, 0.0)
    return f, scale * w * u


def solve_metric(A, b):
    """NumPy :func:`rmpc_jax.rmp.solve_metric` for n = 2 (closed-form pseudo-inverse)."""
    A = 0.5 * (A + A.T)
    a, c, o = A[0, 0], A[1, 1], A[0, 1]
    tr = a + c
    det = a * c - o * o
    if det > rmp.tuning.PINV_RTOL * tr * tr:
        P = np.array([[c, -o], [-o, a]]) / det
    elif tr > 1e-30:
        P = A / tr / tr
    else:
        P = np.zeros((2, 2))
    return P @ b


def push_direction(target_pose, target_shape, obstacle_pose, obstacle_shape, goal, sweep, margin,
                   gain, side, clip=True):  # fmt: skip
    """NumPy ``rmpc_jax.rmp.detour``: unit push direction ``u`` (2,) and its turn ``psi`` ()."""
    c = target_pose[:2]
    to_goal = goal - c
    L = safe_norm(to_goal)
    u0 = to_goal / max(L, 1e-6) if L > 1e-6 else _GOAL_FALLBACK
    if len(obstacle_pose) == 0:
        return u0, 0.0
    n0 = perp(u0)
    o = obstacle_pose[:, :2] - c[None, :]  # (M, 2)
    s, e = o @ u0, o @ n0
    d = np.sqrt(s * s + e * e + 1e-12)
    oh = obstacle_shape
    rho = np.sqrt(oh[:, 0] ** 2 + oh[:, 1] ** 2) + oh[:, 2]
    R = sweep + rho + margin
    alpha = np.arctan2(e, s)
    beta = np.arcsin(np.clip(R / d, 0.0, 1.0))
    t = np.clip(s / max(L, 1e-6), 0.0, 1.0)
    gap = np.sqrt((s - t * L) ** 2 + e * e + 1e-12)
    touch = math.sqrt(target_shape[0] ** 2 + target_shape[1] ** 2) + target_shape[2] + rho
    goal_gap = np.sqrt(np.sum((goal[None, :] - obstacle_pose[:, :2]) ** 2, -1))
    reachable = smoothstep((goal_gap - touch) / np.maximum(R - touch, 1e-6))
    w = (np.abs(alpha) < beta) * smoothstep(4.0 * (R - gap) / R) * reachable
    psi_l = float(np.max(w * (alpha + beta)))
    psi_r = float(np.min(w * (alpha - beta)))
    left = psi_l + psi_r < side * (psi_l - psi_r)
    psi = gain * (psi_l if left else psi_r)
    if clip:
        psi = float(np.clip(psi, -rmp.tuning.DETOUR_MAX, rmp.tuning.DETOUR_MAX))
    return math.cos(psi) * u0 + math.sin(psi) * n0, psi


def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def snap_direction(u, yaw, limit, facing, turn):
    """NumPy ``rmpc_jax.rmp.snap_direction`` (with ``facing`` and ``turn``)."""
    e1, e2 = axes(yaw)
    a = math.atan2(u @ e2, u @ e1)
    quarter = 0.5 * math.pi
    f = math.atan2(facing @ e2, facing @ e1)
    qf = round(f / quarter) * quarter
    if abs(turn) > 1e-6:  # detour: one-sided, the facing face as memory
        sense = 1.0 if turn >= 0.0 else -1.0
        d = sense * _wrap(a - qf)
        if d > limit:
            t = qf + sense * quarter
        elif d > -quarter:
            t = qf + sense * min(max(d, 0.0), limit)
        else:
            t = qf - sense * quarter + sense * min(max(d + quarter, -limit), limit)
    else:
        q = qf if abs(_wrap(a - qf)) < quarter / 2 + rmp.tuning.FACE_HYSTERESIS else round(a / quarter) * quarter
        t = q + min(max(_wrap(a - q), -limit), limit)
    return math.cos(t) * e1 + math.sin(t) * e2


def rmp_accel(robot, scene, weights) -> np.ndarray:
    """NumPy port of :func:`rmpc_jax.rmp.rmp_accel` (float64).

    Args:
      robot: anything with ``pos (2,)``, ``vel (2,)``, ``radius ()`` and optional ``half (2,)``,
        ``yaw ()`` (e.g. ``rmp.RobotState``; a missing or None ``half`` is a disc).
      scene: anything with the fields of ``rmp.SceneState``.
      weights: (W,) laid out as :data:`rmpc_jax.rmp.WEIGHT_NAMES`.

    Returns:
      (2,) acceleration (m/s^2), not clipped.
    """
    f64 = lambda x: np.asarray(x, np.float64)  # noqa: E731
    p, v, rp = f64(robot.pos), f64(robot.vel), float(robot.radius)
    half, yaw = getattr(robot, "half", None), getattr(robot, "yaw", None)
    faces = bool(getattr(robot, "faces", False))
    tp, ts = f64(scene.target_pose), f64(scene.target_shape)
    op, osh, goal = f64(scene.obstacle_pose), f64(scene.obstacle_shape), f64(scene.goal)
    wv = f64(weights)
    if wv.shape != (len(_INDEX),):
        raise ValueError(f"weights: shape {wv.shape}; expected ({len(_INDEX)},)")
    w = {name: float(wv[i]) for name, i in _INDEX.items()}

    pose_r, shape_r = robot_footprint(p, rp, half, yaw)
    c = tp[:2]
    hx, hy, hr = ts
    h = 0.5 * (hx + hy) + hr
    to_goal0 = goal - c
    u0 = to_goal0 / safe_norm(to_goal0) if safe_norm(to_goal0) > 1e-6 else _GOAL_FALLBACK
    sweep = support_distance(perp(u0), ts, tp[2])  # half-width swept toward the goal
    u, psi = push_direction(tp, ts, op, osh, goal, sweep, w["detour_margin"],
                            w["detour_gain"], w["detour_side"], clip=not faces)  # fmt: skip
    if faces:  # a push direction the robot's fixed faces can make
        u = snap_direction(u, pose_r[2], w["push_max"], c - p, psi)
    u_perp = perp(u)
    # Off-centre push during a detour, shifted along the robot's lateral axis: the push
    # geometry is built round c_v.
    spare = support_distance(u_perp, shape_r, pose_r[2]) - support_distance(u_perp, ts, tp[2])
    toward = float(np.clip(psi / rmp.tuning.OFFSET_RAMP, -1.0, 1.0))
    e_r = axes(pose_r[2])[1]
    c_v = c + (w["push_offset"] * max(spare, 0.0) * toward * float(e_r @ u_perp)) * e_r
    rel = p - c_v
    local = np.array([rel @ u, rel @ u_perp])

    clearance, n_t, dd_t, curv_t = pair_jet(pose_r, v, shape_r, tp, ts)
    reach_r = ray_distance(u, shape_r, pose_r[2])
    reach = ray_distance(-u, ts, tp[2]) + reach_r
    p_pre = c_v - u * reach
    # Gates: behind the target, measured from the push axis (offset across u against reach).
    rho = safe_norm(rel)
    along = -float(rel @ u)
    cos_behind = along / max(rho, 1e-6)
    across = abs(float(rel @ u_perp)) - max(spare, 0.0)
    g_lat = smoothstep((reach * rmp.tuning.SIN_CONE_OUT - across) / (reach * (rmp.tuning.SIN_CONE_OUT - rmp.tuning.SIN_CONE_IN)))
    g_cone = g_lat * smoothstep(along / (0.5 * reach))
    g_contact = 1.0 - smoothstep((clearance - rmp.tuning.CONTACT_NEAR) / (rmp.tuning.CONTACT_FAR - rmp.tuning.CONTACT_NEAR))
    g_push = g_cone * g_contact

    A = np.zeros((2, 2))
    b = np.zeros(2)

    def add2(f, M):  # 2-D leaf, Jacobian I
        nonlocal A, b
        A = A + M
        b = b + M @ f

    def add1(grad, f, m, curv):  # 1-D leaf with Jacobian grad (2,)
        nonlocal A, b
        A = A + m * np.outer(grad, grad)
        b = b + grad * (m * (f - curv))

    # Approach, toward where the two footprints' boundaries meet on the push axis (p_pre).
    f_app, M_app = goal_attractor(p - p_pre, v, w["approach_gain"], w["approach_damping"],
                                  w["approach_scale"])  # fmt: skip
    g_front = smoothstep(-cos_behind / rmp.tuning.COS_FRONT)
    M_axis = float(u @ M_app @ u) * np.outer(u, u)
    add2(f_app, (1.0 - g_push) * ((1.0 - g_front) * M_app + g_front * M_axis))

    # Goal (carried target), its goal turned with u.
    to_goal = goal - c
    f_goal, M_goal = goal_attractor(-safe_norm(to_goal) * u, v, w["goal_gain"],
                                    w["approach_damping"], 1.0)  # fmt: skip
    add2(f_goal, w["goal_scale"] * g_push * M_goal)

    # Pushing field, seen from the disc of the robot's bounding radius behind its leading edge.
    xs, ys = (local[0] + reach_r - rp) / h, local[1] / h
    field = np.array([
        w["field_a1"] * xs * xs - w["field_a2"] * ys * ys - w["field_a3"],
        w["field_a4"] * xs * ys,
    ])  # fmt: skip
    vf = soft_normalize(field, rmp.tuning.FIELD_SOFTNESS)
    slow = safe_norm(soft_normalize(to_goal, rmp.tuning.ATTRACTOR_SOFTNESS))
    v_des = w["field_speed"] * slow * (vf[0] * u + vf[1] * u_perp)
    locality = 1.0 / (1.0 + (max(clearance, 0.0) / rmp.tuning.FIELD_REACH) ** 2)
    add2(w["track_gain"] * (v_des - v), w["field_scale"] * locality * np.eye(2))

    # Orbit and robot-vs-target avoidance.
    phi = math.atan2(-local[1], -local[0])
    t_hat = perp(rel / max(safe_norm(rel), 1e-6))
    v_t = -w["orbit_speed"] * float(np.clip(phi / rmp.tuning.ORBIT_ANGLE, -1.0, 1.0))
    add1(t_hat, w["track_gain"] * (v_t - float(t_hat @ v)), w["orbit_scale"] * (1.0 - g_cone), 0.0)
    f_tgt, m_tgt = distance_avoidance(clearance - w["target_margin"], dd_t, w["target_scale"],
                                      w["avoid_gain"], w["avoid_damping"], w["avoid_range"])  # fmt: skip
    add1(n_t, f_tgt, (1.0 - g_cone) * m_tgt, curv_t)

    # Robot vs each obstacle, and the carried target vs each obstacle.
    for pose, shape, margin, scale in (
        (pose_r, shape_r, w["obstacle_margin"], w["obstacle_scale"]),
        (tp, ts, w["carried_margin"], g_push * w["carried_scale"]),
    ):
        for i in range(len(op)):
            d, g, dd, curv = pair_jet(pose, v, shape, op[i], osh[i])
            f, m = distance_avoidance(d - margin, dd, scale, w["avoid_gain"], w["avoid_damping"],
                                      w["avoid_range"])  # fmt: skip
            add1(g, f, m, curv)

    # Damping.
    add2(-w["damping_gain"] * v, w["damping_scale"] * np.eye(2))
    return solve_metric(A, b)
