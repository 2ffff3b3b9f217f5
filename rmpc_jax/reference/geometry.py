"""NumPy geometry of the reference field (float64): helpers, signed distances and their jets.

:func:`sdf_hess` gives the signed distance of a rounded box with its gradient and Hessian,
written out analytically where the JAX field (:mod:`rmpc_jax.rmp.geometry`) differentiates;
:func:`pair_jet` combines two of them through the soft max of ``rmp.footprint_distance``
(``grad = s_a g_a + s_b g_b``, ``Hess = s_a H_a + s_b H_b + s_a s_b (g_a - g_b)(g_a - g_b)^T
/ T`` with the softmax weights ``s``), holding the normals inside the support distances
constant as the JAX version's ``stop_gradient`` does.
"""

from __future__ import annotations

import math

import numpy as np

from rmpc_jax import rmp
from rmpc_jax.vec import TINY


def safe_norm(x):
    """Euclidean norm of ``x`` (2,), 0 below ``TINY`` (NumPy :func:`rmpc_jax.vec.safe_norm`)."""
    s = float(x @ x)
    return math.sqrt(s) if s > TINY else 0.0


def smoothstep(t):
    """Cubic smoothstep of ``t`` clipped to [0, 1] (NumPy :func:`rmpc_jax.vec.smoothstep`)."""
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def perp(v):
    """``v`` (2,) turned a quarter turn counter-clockwise."""
    return np.array([-v[1], v[0]])


def axes(yaw):
    """Unit axes ``e1, e2`` (2,) of a frame at ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c, s]), np.array([-s, c])


def soft_normalize(v, alpha):
    """NumPy :func:`rmpc_jax.rmp.soft_normalize`."""
    z = safe_norm(v)
    return v / (z + math.log1p(math.exp(-2.0 * alpha * z)) / alpha)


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
            H_local = D @ (np.eye(2) - np.outer(unit, unit)) @ D / n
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
    e1, e2 = axes(yaw)
    return abs(direction @ e1) * shape[0] + abs(direction @ e2) * shape[1] + shape[2]


def ray_distance(direction, shape, yaw):
    """NumPy :func:`rmpc_jax.rmp.ray_distance`."""
    e1, e2 = axes(yaw)
    a1 = max(abs(direction @ e1), 1e-6)
    a2 = max(abs(direction @ e2), 1e-6)
    return min(shape[0] / a1, shape[1] / a2) + shape[2]


def robot_footprint(pos, radius, half=None, yaw=None):
    """NumPy :func:`rmpc_jax.rmp.robot_footprint`: ``pose (3,), shape (3,)``."""
    half = np.zeros(2) if half is None else np.asarray(half, np.float64)
    yaw = 0.0 if yaw is None else float(yaw)
    rounding = max(radius - safe_norm(half), 0.0)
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
    T = rmp.tuning.SMAX_T
    hi, lo = max(d_ab, d_ba), min(d_ab, d_ba)
    e = math.exp((lo - hi) / T)
    d = hi + T * math.log1p(e) - T * math.log(2.0)
    s_hi, s_lo = 1.0 / (1.0 + e), e / (1.0 + e)  # softmax weights of the larger, smaller
    s_ab, s_ba = (s_hi, s_lo) if d_ab >= d_ba else (s_lo, s_hi)
    dg = g_ab - g_ba
    g = s_ab * g_ab + s_ba * g_ba
    H = s_ab * H_b + s_ba * H_a + (s_ab * s_ba / T) * np.outer(dg, dg)
    curv = float(np.clip(vel @ H @ vel, -rmp.tuning.MAX_CURVATURE, rmp.tuning.MAX_CURVATURE))
    return d, g, float(g @ vel), curv
