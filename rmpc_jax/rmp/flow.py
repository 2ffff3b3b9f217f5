"""Generic RMPflow on the plane: leaves, pullback and resolution, and the navigation field.

RMPflow (Cheng et al., 2018) combines local Riemannian motion policies. Leaf ``l`` lives in
its own task space ``x_l = phi_l(q)`` with Jacobian ``J_l = d phi_l / dq``; it proposes an
acceleration ``f_l`` and a metric ``M_l`` (how much it cares, per direction). The root
acceleration is the metric-weighted least-squares compromise::

    a = pinv(sum_l J_l^T M_l J_l) sum_l J_l^T M_l (f_l - Jdot_l qdot)

Here ``q`` is the robot's planar position (n = 2). Every leaf is a pure function
``(x, xdot) -> (f, M)``, every map returns its Jacobian (analytic or ``jax.jvp``), and the
resolution (:func:`pullback`, :func:`resolve`) is a pure function of stacked arrays, so the
tree is flat: its number of leaves follows from array shapes (``M`` obstacles), nothing is
mutable and nothing recurses at trace time. A *group* is a tuple ``(J, f, M, Jdot_qdot)`` of
L leaves of one task dimension, as :func:`pullback` takes it; :func:`sum_pullbacks` adds
groups of different dimensions.

The leaves are designed as ``(f, M)`` pairs directly: the GDS curvature terms of a
position-dependent metric (``xi`` in the paper) are left out, as in most practical RMP
implementations; damping keeps the flow stable.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from rmpc_jax.rmp.geometry import pair_jet, robot_footprint
from rmpc_jax.rmp.state import RobotState
from rmpc_jax.rmp.tuning import (
    ATTRACTOR_SIGMA,
    ATTRACTOR_SOFTNESS,
    AVOID_ZMIN,
    METRIC_FLOOR,
    PINV_RTOL,
    V_APPROACH,
    V_OFF,
)
from rmpc_jax.rmp.weights import unpack
from rmpc_jax.vec import safe_norm, smoothstep


def soft_normalize(v: jax.Array, alpha: float) -> jax.Array:
    """RMPflow's soft normalisation ``v / h(|v|)``, ``h(z) = z + log(1 + exp(-2 alpha z)) / alpha``.

    It is ``v / |v|`` for ``|v| >> 1 / alpha`` and ``~ alpha v / log 2`` near 0; finite and
    smooth at ``v = 0``.

    Args:
      v: (d,) vector.
      alpha: () or float, inverse softness (1 / units of ``v``).

    Returns:
      (d,) vector of norm < 1.
    """
    z = safe_norm(v)
    return v / (z + jnp.log1p(jnp.exp(-2.0 * alpha * z)) / alpha)


def goal_attractor(x, xd, gain, damping, scale):
    """Goal attractor leaf in the task space ``x = p - p_goal``.

    ``f = -gain s(x) - damping xd`` with ``s`` the soft normalisation (length 0.1 m), so the
    far-field acceleration is ``gain`` and the terminal speed ``gain / damping``. The metric
    blends from directional far away to isotropic near the goal::

        M = scale ((1 - b) s s^T + (b + floor) I),   b = exp(-|x|^2 / (2 sigma^2)).

    Args:
      x: (d,) position relative to the goal (m).
      xd: (d,) velocity (m/s).
      gain: () m/s^2.
      damping: () 1/s.
      scale: () metric scale.

    Returns:
      f (d,), M (d, d).
    """
    s = soft_normalize(x, ATTRACTOR_SOFTNESS)
    f = -gain * s - damping * xd
    b = jnp.exp(-jnp.sum(x * x) / (2.0 * ATTRACTOR_SIGMA**2))
    eye = jnp.eye(x.shape[0], dtype=x.dtype)
    M = scale * ((1.0 - b) * jnp.outer(s, s) + (b + METRIC_FLOOR) * eye)
    return f, M


def distance_avoidance(d, dd, scale, gain, damping, reach):
    """Collision-avoidance leaf in a 1-D distance space (distance minus margin).

    With ``z = max(d / reach, zmin)``: ``w = (1 - z)_+^2 / z`` grows as the distance shrinks
    and is 0 beyond ``reach``; ``u(dd)`` is a C1 ramp that is 0 while receding (faster than
    1 cm/s) and 1 when approaching faster than 0.1 m/s. The acceleration repels with
    ``gain (1 - z)_+^2`` and brakes the approach speed. The floor ``zmin`` keeps everything
    finite in float32 at zero and negative distance (``w <= 48 scale``).

    Args:
      d: () distance beyond the margin (m); may be <= 0.
      dd: () its rate (m/s).
      scale: () metric scale.
      gain: () repulsive acceleration at contact (m/s^2).
      damping: () braking gain on the approach speed (1/s).
      reach: () distance at which the leaf switches off (m).

    Returns:
      f (), M ().
    """
    z = jnp.maximum(d / reach, AVOID_ZMIN)
    near = jnp.maximum(1.0 - z, 0.0)
    w = near * near / z
    u = smoothstep((V_OFF - dd) / (V_OFF + V_APPROACH))
    f = gain * near * near - damping * near * jnp.minimum(dd, 0.0)
    return f, scale * w * u


def pullback(J, f, M, Jdot_qdot=None):
    """Pull L leaves of dimension d back to the root: ``A = sum J^T M J``, ``b = sum J^T M f'``.

    Args:
      J: (L, d, n) Jacobians.
      f: (L, d) leaf accelerations.
      M: (L, d, d) leaf metrics (symmetric PSD).
      Jdot_qdot: (L, d) curvature terms, subtracted from ``f``; zero if None.

    Returns:
      A (n, n), b (n,).
    """
    if Jdot_qdot is not None:
        f = f - Jdot_qdot
    JtM = jnp.einsum("ldn,lde->lne", J, M)  # (L, n, d)
    A = jnp.einsum("lne,lem->nm", JtM, J)
    b = jnp.einsum("lne,le->n", JtM, f)
    return A, b


def solve_metric(A: jax.Array, b: jax.Array) -> jax.Array:
    """``pinv(A) b`` for a symmetric PSD root metric ``A`` (n, n) and force ``b`` (n,).

    For n = 2 (the planar pusher) this is a closed form: the inverse when
    ``det A > 1e-6 tr(A)^2`` (eigenvalue ratio above ~1e-6, like ``pinv``'s float32 cutoff),
    ``A / tr(A)^2`` when A has rank 1, and 0 when A is 0. No SVD, no NaN, cheap under vmap.
    Other n use ``jnp.linalg.pinv``.

    Returns:
      (n,) root acceleration.
    """
    A = 0.5 * (A + A.T)
    if A.shape[0] != 2:
        return jnp.linalg.pinv(A, hermitian=True) @ b
    a, c, o = A[0, 0], A[1, 1], A[0, 1]
    tr = a + c
    det = a * c - o * o
    full = det > PINV_RTOL * tr * tr
    rank1 = tr > 1e-30
    adj = jnp.stack([jnp.stack([c, -o]), jnp.stack([-o, a])])
    inv_full = adj / jnp.where(full, det, 1.0)
    safe_tr = jnp.where(rank1, tr, 1.0)
    inv_rank1 = (A / safe_tr) / safe_tr  # divide twice: tr^2 may underflow
    P = jnp.where(full, inv_full, jnp.where(rank1, inv_rank1, 0.0))
    return P @ b


def resolve(J, f, M, Jdot_qdot=None):
    """RMPflow resolution ``pinv(sum J^T M J) sum J^T M (f - Jdot qdot)``.

    Args:
      J: (L, d, n) Jacobians.
      f: (L, d) leaf accelerations.
      M: (L, d, d) leaf metrics.
      Jdot_qdot: (L, d) or None.

    Returns:
      (n,) root acceleration.
    """
    return solve_metric(*pullback(J, f, M, Jdot_qdot))


def sum_pullbacks(groups):
    """Sum the pullbacks of leaf groups ``(J, f, M, Jdq)`` of different task dimensions.

    Returns:
      A (n, n), b (n,): feed them to :func:`solve_metric`.
    """
    parts = [pullback(*g) for g in groups]
    A = sum(p[0] for p in parts)
    b = sum(p[1] for p in parts)
    return A, b


def leaf_2d(f, M):
    """A 2-D leaf ``f (2,), M (2, 2)`` with identity Jacobian, as a group of one."""
    eye = jnp.eye(2, dtype=f.dtype)
    return eye[None], f[None], M[None], None


def leaves_1d(grad, f, m, curv):
    """L 1-D leaves ``grad (L, 2), f (L,), m (L,), curv (L,)`` as a group."""
    return grad[:, None, :], f[:, None], m[:, None, None], curv[:, None]


def obstacle_group(pose, shape, vel, obstacle_pose, obstacle_shape, margin, scale, w):
    """Avoidance leaves of a footprint ``(pose, shape)`` moving with ``vel`` vs each obstacle.

    Distance = :func:`~rmpc_jax.rmp.footprint_distance` - margin (M leaves of
    :func:`distance_avoidance`).

    Args:
      pose: (3,) pose of the moving footprint.
      shape: (3,) its ``(hx, hy, r)``.
      vel: (2,) its velocity (that of the robot, for a carried target too).
      obstacle_pose: (M, 3), M may be 0.
      obstacle_shape: (M, 3).
      margin: () clearance subtracted from each distance (m).
      scale: () metric scale.
      w: unpacked weights (``avoid_gain``, ``avoid_damping``, ``avoid_range``).

    Returns:
      A group of M 1-D leaves, as :func:`leaves_1d`.
    """
    jet = jax.vmap(pair_jet, in_axes=(None, None, None, 0, 0))
    d, g, dd, curv = jet(pose, vel, shape, obstacle_pose, obstacle_shape)  # (M,), (M, 2), ...
    leaf = jax.vmap(distance_avoidance, in_axes=(0, 0, None, None, None, None))
    f, m = leaf(d - margin, dd, scale, w["avoid_gain"], w["avoid_damping"], w["avoid_range"])
    return leaves_1d(g, f, m, curv)


def damping_group(vel, w):
    """The damping leaf ``f = -damping_gain vel``, metric ``damping_scale I``, as a group of one."""
    eye = jnp.eye(2, dtype=vel.dtype)
    return leaf_2d(-w["damping_gain"] * vel, w["damping_scale"] * eye)


def navigation_accel(
    robot: RobotState,
    goal: jax.Array,
    obstacle_pose: jax.Array,
    obstacle_shape: jax.Array,
    weights: jax.Array,
) -> jax.Array:
    """Point-to-goal field: approach attractor + obstacle avoidance + damping, no target.

    Uses the ``approach_*``, ``obstacle_*``, ``avoid_*`` and ``damping_*`` weights; useful for
    moving the pusher to a pose and as the tested core of :func:`~rmpc_jax.rmp.rmp_accel`.

    Args:
      robot: the pusher.
      goal: (2,) where its position should go.
      obstacle_pose: (M, 3), M may be 0.
      obstacle_shape: (M, 3).
      weights: (W,), see :data:`~rmpc_jax.rmp.WEIGHT_NAMES`.

    Returns:
      (2,) acceleration (m/s^2), not clipped.
    """
    w = unpack(weights)
    p, v = robot.pos, robot.vel
    f_att, M_att = goal_attractor(
        p - goal, v, w["approach_gain"], w["approach_damping"], w["approach_scale"]
    )
    pose_r, shape_r = robot_footprint(robot)
    groups = [
        leaf_2d(f_att, M_att),
        obstacle_group(
            pose_r,
            shape_r,
            v,
            obstacle_pose,
            obstacle_shape,
            w["obstacle_margin"],
            w["obstacle_scale"],
            w,
        ),
        damping_group(v, w),
    ]
    return solve_metric(*sum_pullbacks(groups))
