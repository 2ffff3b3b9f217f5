"""Footprint geometry: signed distances, support and ray distances of rounded-box footprints.

A footprint is a rounded box ``(hx, hy, r)`` at a pose ``(x, y, yaw)``: a box is
``(hx, hy, 0)``, a disc ``(0, 0, r)``. The robot is one too (:func:`robot_footprint`).
Clearances between footprints are :func:`footprint_distance`, a smooth lower bound that reads
0 in face contact, and reaches along a direction are :func:`ray_distance` /
:func:`support_distance`. The jets (:func:`jet`, :func:`pair_jet`, :func:`sdf_jet`) give a
distance map's value, gradient, rate and curvature term for the avoidance leaves.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from rmpc_jax.rmp.state import RobotState
from rmpc_jax.rmp.tuning import MAX_CURVATURE, SMAX_T
from rmpc_jax.vec import safe_norm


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
        jnp.abs(jnp.dot(direction, e1)) * shape[0]
        + jnp.abs(jnp.dot(direction, e2)) * shape[1]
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
    a1 = jnp.maximum(jnp.abs(jnp.dot(direction, e1)), 1e-6)
    a2 = jnp.maximum(jnp.abs(jnp.dot(direction, e2)), 1e-6)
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
    curv = jnp.clip(jnp.dot(vel, hv), -MAX_CURVATURE, MAX_CURVATURE)
    return d, g, dd, curv


def pair_jet(pose_a, vel, shape_a, pose_b, shape_b):
    """:func:`jet` of :func:`footprint_distance` as footprint ``a`` translates with ``vel``.

    Args:
      pose_a: (3,) pose of the moving footprint.
      vel: (2,) its velocity.
      shape_a: (3,) its ``(hx, hy, r)``.
      pose_b: (3,) pose of the other footprint (at rest).
      shape_b: (3,) its ``(hx, hy, r)``.

    Returns:
      d (), grad (2,), ddot (), curv (), as :func:`jet`.
    """
    fn = lambda p: footprint_distance(jnp.concatenate([p, pose_a[2:]]), shape_a, pose_b, shape_b)  # noqa: E731
    return jet(fn, pose_a[:2], vel)


def sdf_jet(point, vel, pose, shape):
    """:func:`jet` of :func:`footprint_sdf` at ``point`` (2,) moving with ``vel`` (2,).

    Returns:
      d (), grad (2,), ddot () = grad . vel, curv () = vel^T Hess vel (= Jdot qdot).
    """
    return jet(lambda p: footprint_sdf(p, pose, shape), point, vel)
