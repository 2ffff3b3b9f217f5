"""A sequential reference RMPC look-ahead: NumPy RMPflow and C MuJoCo ``mj_step`` in Python loops.

This is the look-ahead the way the paper's PyTorch-and-Bullet code runs it: one sample after
another, one control step after another, the RMPflow field evaluated leaf by leaf on small
arrays in Python, and the simulator stepped once per physics step. It is the baseline of
``ratio_vs_reference`` in :mod:`rmpc_jax.study.bench`; it is not used by any planner.

:func:`rmp_accel` is a float64 NumPy port of the current :func:`rmpc_jax.rmp.rmp_accel`: the
box-aware robot footprint (:func:`robot_footprint`), footprint-to-footprint clearances
(``rmp.footprint_distance``, a soft max of two one-way bounds built from
:func:`support_distance`), :func:`ray_distance` for the pre-push point, the detour push
direction (:func:`push_direction`, which also returns the turn ``psi``), the fixed-face
snapping of the flat pusher (:func:`snap_direction`) and the off-centre push
(``push_offset``); same leaves, same gates, weights read by name from
:data:`rmpc_jax.rmp.WEIGHT_NAMES` and every constant read from the field's public tuning
constants (:mod:`rmpc_jax.rmp.tuning`).

The derivatives the JAX version gets from ``jax.value_and_grad`` / ``jax.jvp`` are written out
analytically (no finite differences): :func:`sdf_hess` gives the signed distance of a rounded
box with its gradient and Hessian, and :func:`pair_jet` combines two of them through the soft
max (``grad = s_a g_a + s_b g_b``, ``Hess = s_a H_a + s_b H_b + s_a s_b (g_a - g_b)(g_a -
g_b)^T / T`` with the softmax weights ``s``), holding the normals inside the support distances
constant as the JAX version's ``stop_gradient`` does. Against float32 JAX ``rmp_accel``
(same float32-rounded inputs) it agrees to 2.0e-5 m/s^2 (max abs error; median 2.6e-7) over
the 260 random states of ``tests/test_reference.py`` (M = 5 and M = 0; the flat pusher at its
own or a random yaw, and disc robots; box, disc, stadium and rounded-box targets and
obstacles; robot far, pushing in contact, near or overlapping objects; detour and straight
pushes), where accelerations are O(1) m/s^2 (up to ~6). :func:`lookahead` gives it the
pusher's box footprint (``robot_half``, ``robot_yaw``), as ``rmpc_jax.planners`` does.
Tie cases of the signed distance (a point exactly on a box diagonal or at a centre), where
JAX averages the tied normals, are not reproduced; nor is float32 rounding at the field's
few discontinuities (the detour's side flip, the orbit's split line in front of the target).

Shapes: M obstacles, W weights, K samples, H horizon, N = M + 1 objects (target first).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from rmpc_jax import rmp, vec

__all__ = [
    "soft_normalize",
    "sdf_hess",
    "support_distance",
    "ray_distance",
    "robot_footprint",
    "pair_jet",
    "goal_attractor",
    "distance_avoidance",
    "solve_metric",
    "push_direction",
    "snap_direction",
    "rmp_accel",
    "lookahead",
]

# The field's public tuning constants (rmpc_jax.rmp.tuning), read so that the port cannot drift.
_TINY = rmp.TINY
_SMAX_T = rmp.SMAX_T
_ATTRACTOR_SOFTNESS = rmp.ATTRACTOR_SOFTNESS
_ATTRACTOR_SIGMA = rmp.ATTRACTOR_SIGMA
_METRIC_FLOOR = rmp.METRIC_FLOOR
_FIELD_SOFTNESS = rmp.FIELD_SOFTNESS
_AVOID_ZMIN = rmp.AVOID_ZMIN
_V_OFF = rmp.V_OFF
_V_APPROACH = rmp.V_APPROACH
_MAX_CURVATURE = rmp.MAX_CURVATURE
_SIN_CONE_IN = rmp.SIN_CONE_IN
_SIN_CONE_OUT = rmp.SIN_CONE_OUT
_FACE_HYSTERESIS = rmp.FACE_HYSTERESIS
_CONTACT_NEAR = rmp.CONTACT_NEAR
_CONTACT_FAR = rmp.CONTACT_FAR
_ORBIT_ANGLE = rmp.ORBIT_ANGLE
_COS_FRONT = rmp.COS_FRONT
_FIELD_REACH = rmp.FIELD_REACH
_OFFSET_RAMP = rmp.OFFSET_RAMP
_GOAL_FALLBACK = np.asarray(rmp.GOAL_FALLBACK, np.float64)
_DETOUR_MAX = rmp.DETOUR_MAX
_PINV_RTOL = rmp.PINV_RTOL
_INDEX = {name: i for i, name in enumerate(rmp.WEIGHT_NAMES)}
_EYE = np.eye(2)


# --------------------------------------------------------------------------- helpers


def _safe_norm(x):
    s = float(x @ x)
    return math.sqrt(s) if s > _TINY else 0.0


def _smoothstep(t):
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _perp(v):
    return np.array([-v[1], v[0]])


def _axes(yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c, s]), np.array([-s, c])


def soft_normalize(v, alpha):
    """NumPy :func:`rmpc_jax.rmp.soft_normalize`."""
    z = _safe_norm(v)
    return v / (z + math.log1p(math.exp(-2.0 * alpha * z)) / alpha)


# --------------------------------------------------------------------------- geometry


def sdf_hess(point, pose, shape):
    """:func:`rmpc_jax.rmp.footprint_sdf` with its gradient (2,) and Hessian (2, 2) in ``point``.

    Outside the core box the distance is ``|max(q, 0)|``: gradient ``S unit`` and Hessian
    ``D (I - unit unit^T) D / |qp|`` in the box frame (``S`` the signs of the local point, ``D``
    those signs masked to the positive components of ``q``); inside it is ``max(q)`` (one-hot
    gradient, zero Hessian).
    """
    c, s = math.cos(pose[2]), math.sin(pose[2])
    R = np.array([[c, -s], [s, c]])  # box frame -> world
    local = R.T @ (point - pose[:2])
    sg = np.sign(local)
    q = np.abs(local) - shape[:2]
    H_local = np.zeros((2, 2))
    g_local = np.zeros(2)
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
            g_local[k] = sg[k]
            d = qp[k] - shape[2]
    else:
        k = int(np.argmax(q))
        g_local[k] = sg[k]
        d = q[k] - shape[2]
    return d, R @ g_local, R @ H_local @ R.T


def support_distance(direction, shape, yaw):
    """NumPy :func:`rmpc_jax.rmp.support_distance`."""
    e1, e2 = _axes(yaw)
    return abs(direction @ e1) * shape[0] + abs(direction @ e2) * shape[1] + shape[2]


def ray_distance(direction, shape, yaw):
    """NumPy :func:`rmpc_jax.rmp.ray_distance`."""
    e1, e2 = _axes(yaw)
    a1 = max(abs(direction @ e1), 1e-6)
    a2 = max(abs(direction @ e2), 1e-6)
    return min(shape[0] / a1, shape[1] / a2) + shape[2]


def robot_footprint(pos, radius, half=None, yaw=None):
    """NumPy :func:`rmpc_jax.rmp.robot_footprint`: ``pose (3,), shape (3,)``."""
    half = np.zeros(2) if half is None else np.asarray(half, np.float64)
    yaw = 0.0 if yaw is None else float(yaw)
    rounding = max(radius - _safe_norm(half), 0.0)
    return np.array([pos[0], pos[1], yaw]), np.array([half[0], half[1], rounding])


def pair_jet(pose_a, vel, shape_a, pose_b, shape_b):
    """:func:`rmpc_jax.rmp.footprint_distance` and its jet as footprint ``a`` translates.

    Analytic version of ``rmp.pair_jet``. With ``x`` the position of ``a``:
    ``d_ab(x) = sdf_b(x) - h_a(n_b)`` (gradient ``n_b``, Hessian ``Hess sdf_b``) and
    ``d_ba(x) = sdf_a(c_b) - h_b(n_a)`` where ``sdf_a(c_b)`` depends on ``c_b - x`` (gradient
    ``-n_a``, Hessian ``Hess sdf_a``); the normals in the support distances are held constant
    (JAX: ``stop_gradient``). The soft max ``T (logaddexp(d_ab/T, d_ba/T) - log 2)`` has
    gradient ``s_ab g_ab + s_ba g_ba`` and Hessian ``s_ab H_ab + s_ba H_ba + s_ab s_ba dg dg^T / T``
    (``s`` the softmax weights, ``dg = g_ab - g_ba``).

    Returns:
      d (), grad (2,), ddot () = grad . vel, curv () = vel^T Hess vel, clipped.
    """
    xa = pose_a[:2]
    sb, n_b, H_b = sdf_hess(xa, pose_b, shape_b)
    d_ab = sb - support_distance(n_b, shape_a, pose_a[2])
    sa, n_a, H_a = sdf_hess(pose_b[:2], pose_a, shape_a)
    d_ba = sa - support_distance(n_a, shape_b, pose_b[2])
    g_ab, g_ba = n_b, -n_a
    T = _SMAX_T
    hi, lo = max(d_ab, d_ba), min(d_ab, d_ba)
    e = math.exp((lo - hi) / T)
    d = hi + T * math.log1p(e) - T * math.log(2.0)
    s_hi, s_lo = 1.0 / (1.0 + e), e / (1.0 + e)  # softmax weights of the larger, smaller
    s_ab, s_ba = (s_hi, s_lo) if d_ab >= d_ba else (s_lo, s_hi)
    dg = g_ab - g_ba
    g = s_ab * g_ab + s_ba * g_ba
    H = s_ab * H_b + s_ba * H_a + (s_ab * s_ba / T) * np.outer(dg, dg)
    curv = float(np.clip(vel @ H @ vel, -_MAX_CURVATURE, _MAX_CURVATURE))
    return d, g, float(g @ vel), curv


# --------------------------------------------------------------------------- leaves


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
                   gain, side, clip=True):  # fmt: skip
    """NumPy ``rmpc_jax.rmp.detour``: unit push direction ``u`` (2,) and its turn ``psi`` ()."""
    c = target_pose[:2]
    to_goal = goal - c
    L = _safe_norm(to_goal)
    u0 = to_goal / max(L, 1e-6) if L > 1e-6 else _GOAL_FALLBACK
    if len(obstacle_pose) == 0:
        return u0, 0.0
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
    psi = gain * (psi_l if left else psi_r)
    if clip:
        psi = float(np.clip(psi, -_DETOUR_MAX, _DETOUR_MAX))
    return math.cos(psi) * u0 + math.sin(psi) * n0, psi


def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def snap_direction(u, yaw, limit, facing, turn):
    """NumPy ``rmpc_jax.rmp.snap_direction`` (with ``facing`` and ``turn``)."""
    e1, e2 = _axes(yaw)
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
        q = qf if abs(_wrap(a - qf)) < quarter / 2 + _FACE_HYSTERESIS else round(a / quarter) * quarter
        t = q + min(max(_wrap(a - q), -limit), limit)
    return math.cos(t) * e1 + math.sin(t) * e2


# --------------------------------------------------------------------------- field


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
    u0 = to_goal0 / _safe_norm(to_goal0) if _safe_norm(to_goal0) > 1e-6 else _GOAL_FALLBACK
    sweep = support_distance(_perp(u0), ts, tp[2])  # half-width swept toward the goal
    u, psi = push_direction(tp, ts, op, osh, goal, sweep, w["detour_margin"],
                            w["detour_gain"], w["detour_side"], clip=not faces)  # fmt: skip
    if faces:  # a push direction the robot's fixed faces can make
        u = snap_direction(u, pose_r[2], w["push_max"], c - p, psi)
    u_perp = _perp(u)
    # Off-centre push during a detour, shifted along the robot's lateral axis: the push
    # geometry is built round c_v.
    spare = support_distance(u_perp, shape_r, pose_r[2]) - support_distance(u_perp, ts, tp[2])
    toward = float(np.clip(psi / _OFFSET_RAMP, -1.0, 1.0))
    e_r = _axes(pose_r[2])[1]
    c_v = c + (w["push_offset"] * max(spare, 0.0) * toward * float(e_r @ u_perp)) * e_r
    rel = p - c_v
    local = np.array([rel @ u, rel @ u_perp])

    clearance, n_t, dd_t, curv_t = pair_jet(pose_r, v, shape_r, tp, ts)
    reach_r = ray_distance(u, shape_r, pose_r[2])
    reach = ray_distance(-u, ts, tp[2]) + reach_r
    p_pre = c_v - u * reach
    # Gates: behind the target, measured from the push axis (offset across u against reach).
    rho = _safe_norm(rel)
    along = -float(rel @ u)
    cos_behind = along / max(rho, 1e-6)
    across = abs(float(rel @ u_perp)) - max(spare, 0.0)
    g_lat = _smoothstep((reach * _SIN_CONE_OUT - across) / (reach * (_SIN_CONE_OUT - _SIN_CONE_IN)))
    g_cone = g_lat * _smoothstep(along / (0.5 * reach))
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

    # Approach, toward where the two footprints' boundaries meet on the push axis (p_pre).
    f_app, M_app = goal_attractor(p - p_pre, v, w["approach_gain"], w["approach_damping"],
                                  w["approach_scale"])  # fmt: skip
    g_front = _smoothstep(-cos_behind / _COS_FRONT)
    M_axis = float(u @ M_app @ u) * np.outer(u, u)
    add2(f_app, (1.0 - g_push) * ((1.0 - g_front) * M_app + g_front * M_axis))

    # Goal (carried target), its goal turned with u.
    to_goal = goal - c
    f_goal, M_goal = goal_attractor(-_safe_norm(to_goal) * u, v, w["goal_gain"],
                                    w["approach_damping"], 1.0)  # fmt: skip
    add2(f_goal, w["goal_scale"] * g_push * M_goal)

    # Pushing field, seen from the disc of the robot's bounding radius behind its leading edge.
    xs, ys = (local[0] + reach_r - rp) / h, local[1] / h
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
    add2(-w["damping_gain"] * v, w["damping_scale"] * _EYE)
    return solve_metric(A, b)


# --------------------------------------------------------------------------- look-ahead


def _np_clip_norm(v, max_norm):
    """NumPy :func:`rmpc_jax.vec.clip_norm` (float64)."""
    n = math.sqrt(float(v @ v) + vec.TINY)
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
    half = np.asarray(arrays.robot_half, np.float64)
    yaw = float(arrays.robot_yaw)  # the pusher's footprint never turns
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
            robot = rmp.RobotState(d.qpos[rq].copy(), d.qvel[rq].copy(), radius, half, yaw,
                                   faces=compiled.robot.FIXED_FACES)  # fmt: skip
            scene = rmp.SceneState(objs[0], shapes[0], objs[1:], shapes[1:], goal)
            a = _np_clip_norm(rmp_accel(robot, scene, weights[k]), rp.max_accel)
            d.ctrl[:] = _np_clip_norm(d.qvel[rq] + a * dt, rp.max_speed)
            for _ in range(substeps):
                mujoco.mj_step(m, d)
            cur = d.qpos[oq].copy()
            ret += disc[t] * _reward(prev, cur, goal, radii)
            prev = cur
        returns[k] = ret
    return returns
