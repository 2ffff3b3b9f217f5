"""A sequential reference RMPC look-ahead: NumPy RMPflow and C MuJoCo ``mj_step`` in Python loops.

This is the look-ahead the way the paper's PyTorch-and-Bullet code runs it: one sample after
another, one control step after another, the RMPflow field evaluated leaf by leaf on small
arrays in Python, and the simulator stepped once per physics step. It is the baseline of
``ratio_vs_reference`` in :mod:`experiments.bench`; it is not used by any planner.

:func:`rmp_accel` is a float64 NumPy port of :func:`rmpc_jax.rmp.rmp_accel` *as it was on
2026-12-13 before 19:27 UTC* (28 weights; the robot a disc of its bounding radius; distances
by the point-to-footprint SDF): same leaves, same gates, weights read by name from
:data:`rmpc_jax.rmp.WEIGHT_NAMES`, the distance jets that the JAX version gets from
``jax.value_and_grad`` / ``jax.jvp`` written out analytically. Against that version it agreed
to 1.2e-5 m/s^2 (max over 200 random states, float32 JAX). ``rmp.py`` was then rewritten
(box robot footprint, smooth footprint-to-footprint distances, ``push_offset``); this port
does not follow that yet, so it is now *the same leaf structure at a somewhat lower cost per
call* than the current field (the new distances do more work per leaf), which makes
``ratio_vs_reference`` a lower bound. Tie cases of the signed distance (a point exactly on a
box diagonal or at a centre), where JAX averages the tied normals, are not reproduced.

Shapes: M obstacles, W weights, K samples, H horizon, N = M + 1 objects (target first).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from rmpc_jax import rmp

# Constants of rmpc_jax.rmp (private there), read once so the port cannot drift silently.
_ATTRACTOR_SOFTNESS = rmp._ATTRACTOR_SOFTNESS
_ATTRACTOR_SIGMA = rmp._ATTRACTOR_SIGMA
_METRIC_FLOOR = rmp._METRIC_FLOOR
_FIELD_SOFTNESS = rmp._FIELD_SOFTNESS
_AVOID_ZMIN = rmp._AVOID_ZMIN
_V_OFF = rmp._V_OFF
_V_APPROACH = rmp._V_APPROACH
_MAX_CURVATURE = rmp._MAX_CURVATURE
_COS_CONE_IN = rmp._COS_CONE_IN
_COS_CONE_OUT = rmp._COS_CONE_OUT
_CONTACT_NEAR = rmp._CONTACT_NEAR
_CONTACT_FAR = rmp._CONTACT_FAR
_ORBIT_ANGLE = rmp._ORBIT_ANGLE
_COS_FRONT = rmp._COS_FRONT
_FIELD_REACH = rmp._FIELD_REACH
_GOAL_FALLBACK = np.asarray(rmp._GOAL_FALLBACK, np.float64)
_DETOUR_MAX = rmp._DETOUR_MAX
_PINV_RTOL = rmp._PINV_RTOL
_INDEX = {name: i for i, name in enumerate(rmp.WEIGHT_NAMES)}
_EYE = np.eye(2)


# --------------------------------------------------------------------------- helpers


def _safe_norm(x):
    s = float(x @ x)
    return math.sqrt(s) if s > 1e-12 else 0.0


def _smoothstep(t):
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _perp(v):
    return np.array([-v[1], v[0]])


def soft_normalize(v, alpha):
    """NumPy :func:`rmpc_jax.rmp.soft_normalize`."""
    z = _safe_norm(v)
    return v / (z + math.log1p(math.exp(-2.0 * alpha * z)) / alpha)


def sdf_jet(point, vel, pose, shape):
    """Signed distance to a rounded box, its gradient (2,), rate and ``vel^T Hess vel`` (clipped).

    Analytic version of ``rmp._sdf_jet``: outside the core box the distance is ``|max(q, 0)|``
    (Hessian ``D (I - n n^T) D / |qp|`` in the box frame, D masking the positive components);
    inside it is ``max(q)`` (constant gradient, zero Hessian).
    """
    c, s = math.cos(pose[2]), math.sin(pose[2])
    R = np.array([[c, -s], [s, c]])  # box frame -> world
    local = R.T @ (point - pose[:2])
    sg = np.sign(local)
    q = np.abs(local) - shape[:2]
    if q.max() > 0.0:
        pos = q > 0.0
        qp = np.where(pos, q, 0.0)
        sq = float(qp @ qp)
        if sq > 1e-30:
            n = math.sqrt(sq)
            unit = qp / n
            g_local = sg * unit
            D = np.diag(sg * pos)
            H_local = D @ (_EYE - np.outer(unit, unit)) @ D / n
            d = n - shape[2]
        else:  # within 1e-15 m of the core box: distance = largest component
            k = int(np.argmax(qp))
            g_local = np.zeros(2)
            g_local[k] = sg[k]
            H_local = np.zeros((2, 2))
            d = qp[k] - shape[2]
    else:
        k = int(np.argmax(q))
        g_local = np.zeros(2)
        g_local[k] = sg[k]
        H_local = np.zeros((2, 2))
        d = q[k] - shape[2]
    g = R @ g_local
    vl = R.T @ vel
    curv = float(np.clip(vl @ H_local @ vl, -_MAX_CURVATURE, _MAX_CURVATURE))
    return d, g, float(g @ vel), curv


def goal_attractor(x, xd, gain, damping, scale):
    """NumPy :func:`rmpc_jax.rmp.goal_attractor`: ``f (2,), M (2, 2)``."""
    s = soft_normalize(x, _ATTRACTOR_SOFTNESS)
    f = -gain * s - damping * xd
    b = math.exp(-float(x @ x) / (2.0 * _ATTRACTOR_SIGMA**2))
    M = scale * ((1.0 - b) * np.outer(s, s) + (b + _METRIC_FLOOR) * _EYE)
    return f, M


def distance_avoidance(d, dd, scale, gain, damping, reach):
    """NumPy :func:`rmpc_jax.rmp.distance_avoidance`: ``f (), m ()``."""
    z = max(d / reach, _AVOID_ZMIN)
    near = max(1.0 - z, 0.0)
    w = near * near / z
    u = _smoothstep((_V_OFF - dd) / (_V_OFF + _V_APPROACH))
    f = gain * near * near - damping * near * min(dd, 0.0)
    return f, scale * w * u


def solve_metric(A, b):
    """NumPy :func:`rmpc_jax.rmp.solve_metric` for n = 2 (closed-form pseudo-inverse)."""
    A = 0.5 * (A + A.T)
    a, c, o = A[0, 0], A[1, 1], A[0, 1]
    tr = a + c
    det = a * c - o * o
    if det > _PINV_RTOL * tr * tr:
        P = np.array([[c, -o], [-o, a]]) / det
    elif tr > 1e-30:
        P = A / tr / tr
    else:
        P = np.zeros((2, 2))
    return P @ b


def push_direction(target_pose, target_shape, obstacle_pose, obstacle_shape, goal, sweep, margin,
                   gain, side):  # fmt: skip
    """NumPy :func:`rmpc_jax.rmp.push_direction`: unit push direction (2,)."""
    c = target_pose[:2]
    to_goal = goal - c
    L = _safe_norm(to_goal)
    u0 = to_goal / max(L, 1e-6) if L > 1e-6 else _GOAL_FALLBACK
    if len(obstacle_pose) == 0:
        return u0
    n0 = _perp(u0)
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
    reachable = _smoothstep((goal_gap - touch) / np.maximum(R - touch, 1e-6))
    w = (np.abs(alpha) < beta) * _smoothstep(4.0 * (R - gap) / R) * reachable
    psi_l = float(np.max(w * (alpha + beta)))
    psi_r = float(np.min(w * (alpha - beta)))
    left = psi_l + psi_r < side * (psi_l - psi_r)
    psi = float(np.clip(gain * (psi_l if left else psi_r), -_DETOUR_MAX, _DETOUR_MAX))
    return math.cos(psi) * u0 + math.sin(psi) * n0


# --------------------------------------------------------------------------- field


def rmp_accel(robot, scene, weights) -> np.ndarray:
    """NumPy port of :func:`rmpc_jax.rmp.rmp_accel` (float64).

    Args:
      robot: anything with ``pos (2,)``, ``vel (2,)``, ``radius ()`` (e.g. ``rmp.RobotState``).
      scene: anything with the fields of ``rmp.SceneState``.
      weights: (W,) laid out as :data:`rmpc_jax.rmp.WEIGHT_NAMES`.

    Returns:
      (2,) acceleration (m/s^2), not clipped.
    """
    f64 = lambda x: np.asarray(x, np.float64)  # noqa: E731
    p, v, rp = f64(robot.pos), f64(robot.vel), float(robot.radius)
    tp, ts = f64(scene.target_pose), f64(scene.target_shape)
    op, osh, goal = f64(scene.obstacle_pose), f64(scene.obstacle_shape), f64(scene.goal)
    wv = f64(weights)
    w = {name: float(wv[i]) for name, i in _INDEX.items()}

    c = tp[:2]
    hx, hy, hr = ts
    h = 0.5 * (hx + hy) + hr
    h_min = min(hx, hy) + hr
    r_bound = math.sqrt(hx * hx + hy * hy) + hr
    u = push_direction(tp, ts, op, osh, goal, r_bound, w["detour_margin"], w["detour_gain"],
                       w["detour_side"])  # fmt: skip
    u_perp = _perp(u)
    rel = p - c
    local = np.array([rel @ u, rel @ u_perp])

    d_t, n_t, dd_t, curv_t = sdf_jet(p, v, tp, ts)
    clearance = d_t - rp
    rho = _safe_norm(rel)
    cos_behind = -float(rel @ u) / max(rho, 1e-6)
    g_cone = _smoothstep((cos_behind - _COS_CONE_OUT) / (_COS_CONE_IN - _COS_CONE_OUT))
    g_contact = 1.0 - _smoothstep((clearance - _CONTACT_NEAR) / (_CONTACT_FAR - _CONTACT_NEAR))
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

    # Approach.
    p_pre = c - u * (h_min + rp)
    f_app, M_app = goal_attractor(p - p_pre, v, w["approach_gain"], w["approach_damping"],
                                  w["approach_scale"])  # fmt: skip
    g_front = _smoothstep(-cos_behind / _COS_FRONT)
    M_axis = float(u @ M_app @ u) * np.outer(u, u)
    add2(f_app, (1.0 - g_push) * ((1.0 - g_front) * M_app + g_front * M_axis))

    # Goal (carried target).
    to_goal = goal - c
    f_goal, M_goal = goal_attractor(-_safe_norm(to_goal) * u, v, w["goal_gain"],
                                    w["approach_damping"], 1.0)  # fmt: skip
    add2(f_goal, w["goal_scale"] * g_push * M_goal)

    # Pushing field.
    xs, ys = local[0] / h, local[1] / h
    field = np.array([
        w["field_a1"] * xs * xs - w["field_a2"] * ys * ys - w["field_a3"],
        w["field_a4"] * xs * ys,
    ])  # fmt: skip
    vf = soft_normalize(field, _FIELD_SOFTNESS)
    slow = _safe_norm(soft_normalize(to_goal, _ATTRACTOR_SOFTNESS))
    v_des = w["field_speed"] * slow * (vf[0] * u + vf[1] * u_perp)
    locality = 1.0 / (1.0 + (max(clearance, 0.0) / _FIELD_REACH) ** 2)
    add2(w["track_gain"] * (v_des - v), w["field_scale"] * locality * _EYE)

    # Orbit and robot-vs-target avoidance.
    phi = math.atan2(-local[1], -local[0])
    t_hat = _perp(rel / max(_safe_norm(rel), 1e-6))
    v_t = -w["orbit_speed"] * float(np.clip(phi / _ORBIT_ANGLE, -1.0, 1.0))
    add1(t_hat, w["track_gain"] * (v_t - float(t_hat @ v)), w["orbit_scale"] * (1.0 - g_cone), 0.0)
    f_tgt, m_tgt = distance_avoidance(clearance - w["target_margin"], dd_t, w["target_scale"],
                                      w["avoid_gain"], w["avoid_damping"], w["avoid_range"])  # fmt: skip
    add1(n_t, f_tgt, (1.0 - g_cone) * m_tgt, curv_t)

    # Robot vs each obstacle, and the carried target vs each obstacle.
    for point, offset, scale in (
        (p, rp + w["obstacle_margin"], w["obstacle_scale"]),
        (c, r_bound + w["carried_margin"], g_push * w["carried_scale"]),
    ):
        for i in range(len(op)):
            d, g, dd, curv = sdf_jet(point, v, op[i], osh[i])
            f, m = distance_avoidance(d - offset, dd, scale, w["avoid_gain"], w["avoid_damping"],
                                      w["avoid_range"])  # fmt: skip
            add1(g, f, m, curv)

    # Damping.
    add2(-w["damping_gain"] * v, w["damping_scale"] * _EYE)
    return solve_metric(A, b)


# --------------------------------------------------------------------------- look-ahead


def _clip_norm(v, max_norm):
    n = math.sqrt(float(v @ v) + 1e-12)
    return v * min(1.0, max_norm / n)


def _reward(prev, cur, goal, radii):
    """NumPy :func:`rmpc_jax.rollout.reward`."""
    d_prev = np.linalg.norm(prev[0, :2] - goal)
    d_cur = np.linalg.norm(cur[0, :2] - goal)
    delta = cur[1:] - prev[1:]
    dyaw = np.arctan2(np.sin(delta[:, 2]), np.cos(delta[:, 2]))
    disp = np.stack([delta[:, 0], delta[:, 1], radii[1:] * dyaw], axis=-1)
    return (d_prev - d_cur) - float(np.sum(np.sqrt(np.sum(disp * disp, -1) + 1e-12) - 1e-6))


def lookahead(compiled, qpos, qvel, weights, horizon: int, substeps: int, gamma: float = 0.95):
    """Sequential RMPC look-ahead of K weight vectors; the pusher robot only.

    For each sample: reset an ``MjData`` to ``(qpos, qvel)``, then for each of the H control
    steps evaluate :func:`rmp_accel`, map it to the pusher's velocity command like
    ``Pusher.accel_to_action`` and run ``substeps`` ``mujoco.mj_step`` calls, then the reward.

    Args:
      compiled: a :class:`rmpc_jax.scene.CompiledScene`.
      qpos: (nq,) start joint positions.
      qvel: (nv,) start joint velocities.
      weights: (K, W).
      horizon: H.
      substeps: physics steps per control step.
      gamma: discount.

    Returns:
      (K,) discounted returns.
    """
    m = compiled.mj_model
    d = mujoco.MjData(m)
    rp = compiled.robot_params
    rq, oq = np.asarray(compiled.robot_qpos), np.asarray(compiled.object_qpos)
    arrays = compiled.arrays
    shapes = np.asarray(arrays.shapes, np.float64)
    radii = np.asarray(arrays.radii, np.float64)
    goal = np.asarray(arrays.goal, np.float64)
    radius = float(arrays.robot_radius)
    dt = substeps * m.opt.timestep
    disc = gamma ** np.arange(horizon)
    returns = np.zeros(len(weights))
    for k in range(len(weights)):
        mujoco.mj_resetData(m, d)
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        prev = d.qpos[oq].copy()
        ret = 0.0
        for t in range(horizon):
            objs = d.qpos[oq]
            robot = rmp.RobotState(d.qpos[rq].copy(), d.qvel[rq].copy(), radius)
            scene = rmp.SceneState(objs[0], shapes[0], objs[1:], shapes[1:], goal)
            a = _clip_norm(rmp_accel(robot, scene, weights[k]), rp.max_accel)
            d.ctrl[:] = _clip_norm(d.qvel[rq] + a * dt, rp.max_speed)
            for _ in range(substeps):
                mujoco.mj_step(m, d)
            cur = d.qpos[oq].copy()
            ret += disc[t] * _reward(prev, cur, goal, radii)
            prev = cur
        returns[k] = ret
    return returns
