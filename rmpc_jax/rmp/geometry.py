"""Footprint geometry: signed distances, support and ray distances of rounded-box footprints.

A footprint is a rounded box ``(hx, hy, r)`` at a pose ``(x, y, yaw)``: a box is
``(hx, hy, 0)``, a disc ``(0, 0, r)``. The robot is one too (:func:`robot_footprint`).
Clearances between footprints are :func:`footprint_distance`, a smooth lower bound that reads
0 in face contact, and reaches along a direction are :func:`ray_distance` /
:func:`support_distance`. The jets (:func:`jet`, :func:`pair_jet`, :func:`sdf_jet`) give a
distance map's value, gradient, rate and curvature term for the avoidance leaves:
:func:`jet` by autodiff of any map, :func:`pair_jet` and :func:`sdf_jet` in closed form for
:func:`footprint_distance` and :func:`footprint_sdf` (elementwise on scalars, so that the
field's jets over K samples and M obstacles fuse into a few XLA kernels).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from rmpc_jax.rmp.state import RobotState
from rmpc_jax.rmp.tuning import MAX_CURVATURE, SMAX_T
from rmpc_jax.vec import dot, safe_norm


def footprint_sdf(point: jax.Array, pose: jax.Array, shape: jax.Array) -> jax.Array:
    """Signed distance from a point to a rounded-box footprint.

    The footprint is the box of half-extents ``(hx, hy)`` grown by radius ``r``, at ``pose``.
    The value is exact (negative inside). Gradients are finite everywhere, including the
    centre, the corners and the boundary (where they are the outward normal; at a tie, such
    as the centre of a square or a circle, an average of the tied normals).

    Args:
      point: (2,) query point.
      pose: (3,) ``x, y, yaw`` of the footprint.
      shape: (3,) ``hx, hy, r``.

    Returns:
      () signed distance (m).
    """
    c, s = jnp.cos(pose[2]), jnp.sin(pose[2])
    dx, dy = point[0] - pose[0], point[1] - pose[1]
    local = jnp.stack([c * dx + s * dy, -s * dx + c * dy])
    q = jnp.abs(local) - shape[:2]  # (2,)
    mq = jnp.max(q)
    # Outside the core box the distance is |max(q, 0)|; inside (or on it) it is max(q).
    # Branching on mq > 0 keeps the boundary gradient equal to the face normal. Outside, the
    # norm falls back to the largest component where its square would underflow (< 1e-15 m),
    # so the gradient stays finite and of unit length right up to the boundary.
    qp = jnp.maximum(q, 0.0)
    s = jnp.sum(qp * qp)
    big = s > 1e-30
    outside = jnp.where(big, jnp.sqrt(jnp.where(big, s, 1.0)), jnp.max(qp))
    core = jnp.where(mq > 0.0, outside, mq)
    return core - shape[2]


def frame_axes(yaw: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Unit axes ``e1, e2`` (2,) of a frame at ``yaw``."""
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    return jnp.stack([c, s]), jnp.stack([-s, c])


def support_distance(direction: jax.Array, shape: jax.Array, yaw: jax.Array) -> jax.Array:
    """Support distance of a rounded-box footprint: how far it reaches along ``direction``.

    ``h(d) = max_x d . (x - centre) = |d . e1| hx + |d . e2| hy + r`` over the footprint
    ``(hx, hy, r)`` at ``yaw`` (axes ``e1, e2``). Footprints are centrally symmetric, so
    ``h(-d) = h(d)``.

    Args:
      direction: (2,) unit vector.
      shape: (3,) ``hx, hy, r``.
      yaw: () yaw of the footprint.

    Returns:
      () support distance (m).
    """
    e1, e2 = frame_axes(yaw)
    return (
        jnp.abs(dot(direction, e1)) * shape[0]
        + jnp.abs(dot(direction, e2)) * shape[1]
        + shape[2]
    )


def ray_distance(direction: jax.Array, shape: jax.Array, yaw: jax.Array) -> jax.Array:
    """Distance from a footprint's centre to its boundary along ``direction``.

    ``min(hx / |d . e1|, hy / |d . e2|) + r``: exact for a box (r = 0) and a disc
    (hx = hy = 0), a lower bound for other rounded boxes. It never exceeds
    :func:`support_distance`, with equality along an axis.

    Args:
      direction: (2,) unit vector.
      shape: (3,) ``hx, hy, r``.
      yaw: () yaw of the footprint.

    Returns:
      () distance (m).
    """
    e1, e2 = frame_axes(yaw)
    # One of |d . e_i| is >= 1/sqrt(2), so the min is finite; the floor keeps the other so.
    a1 = jnp.maximum(jnp.abs(dot(direction, e1)), 1e-6)
    a2 = jnp.maximum(jnp.abs(dot(direction, e2)), 1e-6)
    return jnp.minimum(shape[0] / a1, shape[1] / a2) + shape[2]


def robot_footprint(robot: RobotState) -> tuple[jax.Array, jax.Array]:
    """The robot's footprint as a rounded box: ``pose (3,) = (x, y, yaw)``, ``shape (3,)``."""
    dtype = robot.pos.dtype
    half = jnp.zeros(2, dtype) if robot.half is None else jnp.asarray(robot.half, dtype)
    yaw = jnp.zeros((), dtype) if robot.yaw is None else jnp.asarray(robot.yaw, dtype)
    rounding = jnp.maximum(robot.radius - safe_norm(half), 0.0)
    pose = jnp.concatenate([robot.pos, yaw[None]])
    return pose, jnp.concatenate([half, rounding[None]])


def footprint_distance(pose_a, shape_a, pose_b, shape_b) -> jax.Array:
    """Conservative, smooth signed distance between two rounded-box footprints.

    Each footprint's signed distance at the other's centre, less the other's support
    distance along that normal, is a lower bound of the true distance (the second footprint
    lies beyond the supporting line of the first at its closest point)::

        d_ab = sdf_b(c_a) - h_a(n_b(c_a)),   d_ba = sdf_a(c_b) - h_b(n_a(c_b)).

    The result is the soft maximum ``T logaddexp(d_ab/T, d_ba/T) - T log 2`` (T = 5 mm): equal
    to ``max(d_ab, d_ba)`` where the two agree and at most ``T log 2`` (3.5 mm) below it
    elsewhere, so still a lower bound, and smooth. Both bounds are exact for face-to-face
    contact of aligned boxes (the face under the other's centre) and ``d_ba`` is exact for a box
    or disc ``a`` against a disc ``b``. The normals are held constant (``stop_gradient``), so
    the gradient is a blend of the two sdf gradients, finite wherever :func:`footprint_sdf`'s is.

    Args:
      pose_a: (3,) pose of the first footprint.
      shape_a: (3,) its ``(hx, hy, r)``.
      pose_b: (3,) pose of the second.
      shape_b: (3,) its ``(hx, hy, r)``.

    Returns:
      () signed distance (m); negative when they overlap.
    """

    def one_way(pa, sa, pb, sb):
        d, n = jax.value_and_grad(footprint_sdf)(pa[:2], pb, sb)
        return d - support_distance(jax.lax.stop_gradient(n), sa, pa[2])

    d_ab = one_way(pose_a, shape_a, pose_b, shape_b)
    d_ba = one_way(pose_b, shape_b, pose_a, shape_a)
    return SMAX_T * (jnp.logaddexp(d_ab / SMAX_T, d_ba / SMAX_T) - np.log(2.0))


def jet(fn, point, vel):
    """Value, gradient, rate and curvature term of the scalar map ``fn`` (2,) -> () along ``vel``.

    Returns:
      d (), grad (2,), ddot () = grad . vel, curv () = vel^T Hess vel (= Jdot qdot).
    """
    (d, g), (dd, hv) = jax.jvp(jax.value_and_grad(fn), (point,), (vel,))
    # Near a sharp corner the Hessian grows like 1/distance; the clip keeps it physical.
    curv = jnp.clip(dot(vel, hv), -MAX_CURVATURE, MAX_CURVATURE)
    return d, g, dd, curv


def _box_jet(px, py, vx, vy, x0, y0, c, s, hx, hy, r):
    """:func:`footprint_sdf` and its jet in closed form, on scalars.

    The footprint ``(hx, hy, r)`` is at ``(x0, y0)`` with axes ``(c, s)``, ``(-s, c)``; the
    point ``(px, py)`` moves with ``(vx, vy)``. The branches and ties are those that
    ``jax.value_and_grad`` and ``jax.jvp`` take through :func:`footprint_sdf`: outside the core
    box, where ``|max(q, 0)|`` is not tiny, gradient ``sign(l) max(q, 0) / |max(q, 0)|`` and
    ``v^T Hess v = (|w_q|^2 - (g . w)^2) / |max(q, 0)|`` in the box frame (``w`` the
    velocity there, ``w_q`` its part along the positive components of ``q``, halved where a
    component is exactly 0, as ``jnp.maximum`` splits its derivative); elsewhere the
    distance is piecewise linear, its gradient the average of the tied axes' signs (the sign
    of 0 taken as +1, as JAX differentiates ``abs``) and its Hessian 0.

    Returns:
      d, gx, gy (the gradient in the point), ddot = g . v, vHv: all ().
    """
    dx, dy = px - x0, py - y0
    lx, ly = c * dx + s * dy, -s * dx + c * dy  # the point in the box frame
    wx, wy = c * vx + s * vy, -s * vx + c * vy  # its velocity there
    # d|l|/dl as JAX takes it: +1 at l = 0, so the centre has a gradient.
    ax, ay = jnp.where(lx >= 0.0, 1.0, -1.0), jnp.where(ly >= 0.0, 1.0, -1.0)
    qx, qy = jnp.abs(lx) - hx, jnp.abs(ly) - hy
    mq = jnp.maximum(qx, qy)
    qpx, qpy = jnp.maximum(qx, 0.0), jnp.maximum(qy, 0.0)
    ss = qpx * qpx + qpy * qpy
    big = ss > 1e-30
    n = jnp.sqrt(jnp.where(big, ss, 1.0))
    out = mq > 0.0
    smooth = out & big
    core = jnp.where(smooth, n, mq)  # outside but tiny: max(q, 0) = max(q)
    # Piecewise-linear branches: d = max(q), gradient averaged over the tied components.
    ix, iy = (qx == mq).astype(qx.dtype), (qy == mq).astype(qy.dtype)
    cnt = ix + iy
    inv_n = 1.0 / n
    glx = jnp.where(smooth, ax * qpx * inv_n, ax * ix / cnt)
    gly = jnp.where(smooth, ay * qpy * inv_n, ay * iy / cnt)
    dd = glx * wx + gly * wy
    half = lambda q: jnp.where(q > 0.0, 1.0, jnp.where(q == 0.0, 0.5, 0.0))  # noqa: E731
    wqx, wqy = half(qx) * ax * wx, half(qy) * ay * wy
    vhv = jnp.where(smooth, (wqx * wqx + wqy * wqy - dd * dd) * inv_n, 0.0)
    return core - r, c * glx - s * gly, s * glx + c * gly, dd, vhv


def pair_jet(pose_a, vel, shape_a, pose_b, shape_b):
    """:func:`jet` of :func:`footprint_distance` as footprint ``a`` translates with ``vel``.

    In closed form (no autodiff): with ``x`` the position of ``a``,
    ``d_ab(x) = sdf_b(x) - h_a(n_b)`` has gradient ``n_b`` and Hessian ``Hess sdf_b``, and
    ``d_ba(x) = sdf_a(c_b) - h_b(n_a)``, where ``sdf_a(c_b)`` depends on ``c_b - x``, has
    gradient ``-n_a`` and Hessian ``Hess sdf_a`` (the normals in the support distances are
    held, as :func:`footprint_distance`'s ``stop_gradient`` does). The soft maximum
    ``T (logaddexp(d_ab / T, d_ba / T) - log 2)`` has gradient ``s_ab g_ab + s_ba g_ba`` and
    Hessian ``s_ab H_ab + s_ba H_ba + s_ab s_ba (g_ab - g_ba)(g_ab - g_ba)^T / T`` with the
    softmax weights ``s``. Equal to :func:`jet` of :func:`footprint_distance` up to float32
    rounding, ties included; elementwise on scalars, so a vmap over obstacles and samples is
    one fused expression.

    Args:
      pose_a: (3,) pose of the moving footprint.
      vel: (2,) its velocity.
      shape_a: (3,) its ``(hx, hy, r)``.
      pose_b: (3,) pose of the other footprint (at rest).
      shape_b: (3,) its ``(hx, hy, r)``.

    Returns:
      d (), grad (2,), ddot (), curv (), as :func:`jet`.
    """
    xa, ya, ca, sa = pose_a[0], pose_a[1], jnp.cos(pose_a[2]), jnp.sin(pose_a[2])
    xb, yb, cb, sb = pose_b[0], pose_b[1], jnp.cos(pose_b[2]), jnp.sin(pose_b[2])
    vx, vy = vel[0], vel[1]
    f_b, nbx, nby, dd_ab, h_ab = _box_jet(
        xa, ya, vx, vy, xb, yb, cb, sb, shape_b[0], shape_b[1], shape_b[2]
    )
    # The centre of b seen from a moving box a: it moves with -vel in a's frame.
    f_a, nax, nay, dd_ba, h_ba = _box_jet(
        xb, yb, -vx, -vy, xa, ya, ca, sa, shape_a[0], shape_a[1], shape_a[2]
    )
    # Support distances (support_distance) of a along n_b and of b along n_a.
    d_ab = f_b - (
        jnp.abs(nbx * ca + nby * sa) * shape_a[0]
        + jnp.abs(nby * ca - nbx * sa) * shape_a[1]
        + shape_a[2]
    )
    d_ba = f_a - (
        jnp.abs(nax * cb + nay * sb) * shape_b[0]
        + jnp.abs(nay * cb - nax * sb) * shape_b[1]
        + shape_b[2]
    )
    x_ab, x_ba = d_ab / SMAX_T, d_ba / SMAX_T
    lse = jnp.logaddexp(x_ab, x_ba)
    d = SMAX_T * (lse - np.log(2.0))
    s_ab, s_ba = jnp.exp(x_ab - lse), jnp.exp(x_ba - lse)
    grad = jnp.stack([s_ab * nbx - s_ba * nax, s_ab * nby - s_ba * nay])
    ddot = s_ab * dd_ab + s_ba * dd_ba
    diff = dd_ab - dd_ba
    curv = s_ab * h_ab + s_ba * h_ba + s_ab * s_ba * diff * diff / SMAX_T
    return d, grad, ddot, jnp.clip(curv, -MAX_CURVATURE, MAX_CURVATURE)


def sdf_jet(point, vel, pose, shape):
    """:func:`jet` of :func:`footprint_sdf` at ``point`` (2,) moving with ``vel`` (2,).

    In closed form, equal to the autodiff jet up to float32 rounding (ties included).

    Returns:
      d (), grad (2,), ddot () = grad . vel, curv () = vel^T Hess vel (= Jdot qdot).
    """
    c, s = jnp.cos(pose[2]), jnp.sin(pose[2])
    d, gx, gy, dd, vhv = _box_jet(
        point[0], point[1], vel[0], vel[1], pose[0], pose[1], c, s, shape[0], shape[1], shape[2]
    )
    return d, jnp.stack([gx, gy]), dd, jnp.clip(vhv, -MAX_CURVATURE, MAX_CURVATURE)
