"""RMPflow acceleration field for planar pushing, with every node weight in one flat array.

RMPflow (Cheng et al., 2018) combines local Riemannian motion policies. Leaf ``l`` lives in
its own task space ``x_l = phi_l(q)`` with Jacobian ``J_l = d phi_l / dq``; it proposes an
acceleration ``f_l`` and a metric ``M_l`` (how much it cares, per direction). The root
acceleration is the metric-weighted least-squares compromise::

    a = pinv(sum_l J_l^T M_l J_l) sum_l J_l^T M_l (f_l - Jdot_l qdot)

Here ``q`` is the pusher's planar position (n = 2). Every leaf is a pure function
``(x, xdot) -> (f, M)``, every map returns its Jacobian (analytic or ``jax.jvp``), and the
resolution (:func:`pullback`, :func:`resolve`) is a pure function of stacked arrays, so the
tree is flat: its number of leaves follows from array shapes (``M`` obstacles), nothing is
mutable and nothing recurses at trace time.

Leaves of :func:`rmp_accel` (target frame: origin at the target centre, x axis along the push
direction ``u``; ``h = m / 2`` with ``m`` the mean footprint size). ``u`` is the unit vector
from the target to the goal unless obstacles block that straight push; then
:func:`push_direction` turns it toward a tangent of the blocking obstacles (inflated by the
half-width the target sweeps and ``detour_margin``), to the side picked by the geometry and
the ``detour_side`` bias, by the fraction ``detour_gain`` of the tangent angle. Sampling
``detour_side`` and ``detour_gain`` gives RMPC detours to either side and the straight push
among its candidates; the approach, orbit, gates and field all follow ``u``, so they
re-position the pusher as the detour turns and unwinds.

A robot that turns (a disc, the RC car) takes at most 25 deg of that turn. The flat pusher
(``RobotState.faces``) keeps its yaw and pushes through one of its four faces; friction at
the bumper cannot drag the object sideways (the MJX table friction acts on each planar joint
separately, so any sideways motion needs the full ``mu m g``), so :func:`snap_direction`
turns ``u`` to within ``push_max`` of a face normal, keeping the face that already looks at
the target; a detour that needs more than that side-steps the target with the next face
round (pushes it square to the goal direction) until a push along the first face clears the
obstacles. During a detour the bumper pushes off-centre: the push geometry is built round
``c_v``, the target centre shifted along the bumper (toward the turn) by ``push_offset`` of
its spare width (its half-width across ``u`` less the target's), so the bumper does not
sweep into the obstacle.

The robot is a footprint too (:class:`RobotState`: a box of half extents ``half`` at a yaw
that, for the flat pusher, never changes, or a disc). Clearances between footprints are
:func:`footprint_distance`, a smooth lower bound that reads 0 in face contact, and reaches
along a direction are :func:`ray_distance` / :func:`support_distance`.

* ``approach``: goal attractor on the robot toward the pre-push point
  ``p_pre = c - u (ray_target(-u) + ray_robot(u))`` behind the target, where the two
  footprints' boundaries meet on the push axis (at or inside contact); off while pushing. In front of the target its
  metric keeps only the push-axis component: the sideways pull toward a point hidden behind
  a flat face would otherwise be a trap.
  For a car-like robot with the pose approach (``RobotState.turn_radius``) this leaf is
  :func:`car_approach` instead: a Reeds–Shepp path to the pre-push *pose*, and "lined up"
  (the push cone) also needs the heading within 20–35 deg of ``u``.
* ``goal``: goal attractor on the target (carried: Jacobian = I), on while pushing; its goal
  is turned with ``u`` (same distance, along ``u``).
* ``field``: the paper's pushing field ``(a1 x^2 - a2 y^2 - a3 h^2, a4 x y)`` (evaluated at
  the disc of the robot's bounding radius behind its leading edge on the push axis) as a
  desired-velocity leaf ``f = k (v_des - qdot)``, soft-normalised to ``field_speed`` and
  slowed as the target nears the goal; its metric fades with the distance to the target
  (see :func:`push_field` for its fixed points and its runaway region in front).
* ``orbit``: tangential desired velocity around the target, the short way round to the side
  opposite the goal; off in the push cone.
* ``target``: collision avoidance robot vs target, gated off in the push cone.
* ``obstacle``: collision avoidance robot vs each obstacle (``M`` leaves, batched).
* ``carried``: collision avoidance target vs each obstacle, with the target treated as
  rigidly carried by the pusher (on while pushing).
* ``damping``: ``f = -k qdot`` with an isotropic metric; it also keeps the root metric full
  rank, so :func:`resolve` is an ordinary inverse in practice.

"Pushing" is the smooth gate ``g_push = g_cone * g_contact``: the robot is lined up behind
the target (its offset from the push axis within ``sin 20-35 deg`` of the pre-push distance,
plus the bumper's spare width; see :func:`_gates`) and within 6 cm of contact (footprint
to footprint). With the pose approach a car must also be lined up as a car, heading
included (``g_line`` of :func:`car_approach`).

All scales, gains, margins and field coefficients live in one ``weights`` array (W,) whose
layout is :data:`WEIGHT_NAMES`; :func:`default_weights` are the fixed weights of the "RMP"
baseline and :func:`sample_weights` draws RMPC's K candidates. Units are metres and seconds:
accelerations are O(0.1-3) m/s^2 and desired speeds 0.2-0.3 m/s, and the caller clips to
the robot's limits (:data:`MAX_SPEED`, :data:`MAX_ACCEL` for the pusher).

The leaves are designed as ``(f, M)`` pairs directly: the GDS curvature terms of a
position-dependent metric (``xi`` in the paper) are left out, as in most practical RMP
implementations; damping keeps the flow stable.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from rmpc_jax import reeds_shepp

__all__ = [
    "DEFAULT_RANGES",
    "LOG_UNIFORM",
    "MAX_ACCEL",
    "MAX_SPEED",
    "NUM_WEIGHTS",
    "RobotState",
    "SceneState",
    "WEIGHT_NAMES",
    "approach_distance",
    "car_approach",
    "default_weights",
    "distance_avoidance",
    "footprint_sdf",
    "goal_attractor",
    "navigation_accel",
    "pullback",
    "push_direction",
    "push_frame",
    "push_field",
    "resolve",
    "rmp_accel",
    "sample_weights",
    "footprint_distance",
    "ray_distance",
    "robot_footprint",
    "soft_normalize",
    "solve_metric",
    "support_distance",
]

# Reference pusher limits (m/s, m/s^2). The field does not clip; the robot layer does.
MAX_SPEED = 0.3
MAX_ACCEL = 2.0

# --------------------------------------------------------------------------- weights

# (name, default, low, high, log-uniform?) -- the single source of the weight layout.
_WEIGHT_TABLE: tuple[tuple[str, float, float, float, bool], ...] = (
    ("approach_scale", 1.0, 0.2, 5.0, True),  # metric scale of the robot attractor
    ("approach_gain", 1.0, 0.3, 3.0, True),  # far-field acceleration, m/s^2
    ("approach_damping", 4.0, 1.5, 10.0, True),  # 1/s, both attractors; speed = gain / damping
    ("goal_scale", 1.0, 0.2, 5.0, True),  # metric scale of the target attractor (pushing)
    ("goal_gain", 1.0, 0.3, 3.0, True),  # m/s^2
    ("field_scale", 1.0, 0.2, 5.0, True),  # metric scale of the pushing field
    ("field_speed", 0.25, 0.1, 0.3, False),  # desired speed of the pushing field, m/s
    ("field_a1", 1.0, 0.5, 2.0, True),  # pushing-field coefficients (paper: all 1)
    ("field_a2", 1.0, 0.5, 2.0, True),
    ("field_a3", 1.0, 0.5, 2.0, True),
    ("field_a4", 1.0, 0.5, 2.0, True),
    ("orbit_scale", 2.0, 0.4, 10.0, True),  # metric scale of the go-around leaf
    ("orbit_speed", 0.2, 0.05, 0.3, False),  # tangential speed around the target, m/s
    ("track_gain", 4.0, 1.5, 10.0, True),  # 1/s, velocity tracking of field and orbit
    ("target_scale", 1.0, 0.2, 5.0, True),  # metric scale, robot-vs-target avoidance
    ("target_margin", 0.02, 0.0, 0.05, False),  # m
    ("obstacle_scale", 1.0, 0.2, 5.0, True),  # metric scale, robot-vs-obstacle avoidance
    ("obstacle_margin", 0.03, 0.0, 0.08, False),  # m
    ("carried_scale", 1.0, 0.2, 5.0, True),  # metric scale, target-vs-obstacle avoidance
    ("carried_margin", 0.03, 0.0, 0.08, False),  # m
    ("avoid_range", 0.15, 0.06, 0.3, True),  # distance beyond the margin where avoidance ends, m
    ("avoid_gain", 2.0, 0.5, 5.0, True),  # repulsive acceleration at contact, m/s^2
    ("avoid_damping", 10.0, 2.0, 20.0, True),  # 1/s, damping of the approach speed
    ("damping_scale", 0.1, 0.02, 0.5, True),  # metric scale of the damping leaf
    ("damping_gain", 2.0, 0.5, 5.0, True),  # 1/s
    ("detour_gain", 1.0, 0.0, 1.5, False),  # fraction of the tangent detour (0: straight push)
    ("detour_side", 0.0, -1.0, 1.0, False),  # side bias of the detour (+1 left, -1 right)
    ("detour_margin", 0.04, 0.0, 0.12, False),  # clearance of the detour round an obstacle, m
    ("push_max", 0.26, 0.1, 0.45, False),  # rad: largest angle between the push direction and
    # a face normal of a robot that pushes with fixed faces (RobotState.faces)
    ("push_offset", 0.5, 0.0, 0.9, False),  # fraction of the bumper's spare width shifted
    # away from the obstacles during a detour (0: centred behind the target)
)

WEIGHT_NAMES: tuple[str, ...] = tuple(row[0] for row in _WEIGHT_TABLE)
"""Name of each entry of the flat ``weights`` array (W,), in order."""

NUM_WEIGHTS = len(WEIGHT_NAMES)

LOG_UNIFORM: tuple[bool, ...] = tuple(row[4] for row in _WEIGHT_TABLE)
"""Whether :func:`sample_weights` draws each weight log-uniformly (scales, gains)."""

DEFAULT_RANGES: np.ndarray = np.array([row[2:4] for row in _WEIGHT_TABLE], np.float32)
"""(W, 2) ``[low, high]`` sampling range of each weight; it contains the default."""
DEFAULT_RANGES.setflags(write=False)

_DEFAULTS = np.array([row[1] for row in _WEIGHT_TABLE], np.float32)
_DEFAULTS.setflags(write=False)
_INDEX = {name: i for i, name in enumerate(WEIGHT_NAMES)}


def default_weights() -> jax.Array:
    """The fixed weights of the "RMP" baseline.

    Returns:
      (W,) float32, laid out as :data:`WEIGHT_NAMES`.
    """
    return jnp.asarray(_DEFAULTS)


def sample_weights(
    key: jax.Array, K: int, ranges: jax.Array | np.ndarray | None = None, include_default=False
) -> jax.Array:
    """Draw K weight vectors, log-uniform for scales and gains, uniform for the rest.

    Args:
      key: PRNG key; the same key gives the same draws.
      K: number of samples (static).
      ranges: (W, 2) ``[low, high]`` per weight; :data:`DEFAULT_RANGES` if None. Log-uniform
        entries (:data:`LOG_UNIFORM`) need ``low > 0``.
      include_default: if True, row 0 is :func:`default_weights` (so the baseline is always
        among the candidates) and rows 1.. are random.

    Returns:
      (K, W) float32.
    """
    ranges = jnp.asarray(DEFAULT_RANGES if ranges is None else ranges, jnp.float32)
    if ranges.shape != (NUM_WEIGHTS, 2):
        raise ValueError(f"ranges: shape {ranges.shape}; expected ({NUM_WEIGHTS}, 2)")
    lo, hi = ranges[None, :, 0], ranges[None, :, 1]  # (1, W)
    log = jnp.asarray(LOG_UNIFORM)[None, :]
    t = jax.random.uniform(key, (K, NUM_WEIGHTS), jnp.float32)
    linear = lo + t * (hi - lo)
    # Non-log entries may have low = 0: keep log() away from them.
    llo = jnp.log(jnp.where(log, lo, 1.0))
    lhi = jnp.log(jnp.where(log, hi, 1.0))
    w = jnp.where(log, jnp.exp(llo + t * (lhi - llo)), linear)
    if include_default:
        w = w.at[0].set(default_weights())
    return w


def _unpack(weights: jax.Array) -> dict[str, jax.Array]:
    """Name -> scalar view of ``weights`` (W,); raises on a wrong shape (static check)."""
    if weights.shape != (NUM_WEIGHTS,):
        raise ValueError(
            f"weights: shape {weights.shape}; expected ({NUM_WEIGHTS},), see rmp.WEIGHT_NAMES"
        )
    return {name: weights[i] for name, i in _INDEX.items()}


# --------------------------------------------------------------------------- state


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class RobotState:
    """The pusher's control point and footprint.

    The footprint is the box of half extents ``half`` at yaw ``yaw``, grown by
    ``radius - |half|`` (clamped at 0): a box whose ``radius`` is its bounding radius is the
    box itself (the flat pusher, ``half = (0.03, 0.10)``), and ``half = None`` (or 0) with
    ``radius`` is a disc.

    Attributes:
      pos: (2,) position of the footprint centre (m).
      vel: (2,) velocity (m/s).
      radius: () bounding radius of the footprint (m).
      half: (2,) half extents in the robot frame (m), or None for a disc.
      yaw: () yaw of the footprint (rad), or None for 0; the pusher's never changes.
      faces: static; True for a box robot that keeps its yaw and pushes with its faces (the
        flat pusher): :func:`rmp_accel` then snaps push directions to within ``push_max``
        of a face normal (:func:`snap_direction`) and side-steps round obstacles that need
        a larger turn (:func:`push_direction`).
      turn_radius: () smallest turning radius (m) of a car-like robot, or None for a robot
        that moves in any direction. With it the approach drives a Reeds–Shepp path to the
        pre-push *pose* (:func:`car_approach`) instead of attracting the point.
      axle: () distance from the control point back to the rear axle (m); with
        ``turn_radius``.
    """

    pos: jax.Array
    vel: jax.Array
    radius: jax.Array
    half: jax.Array | None = None
    yaw: jax.Array | None = None
    faces: bool = dataclasses.field(default=False, metadata=dict(static=True))
    turn_radius: jax.Array | None = None
    axle: jax.Array | None = None


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SceneState:
    """What the field needs of the scene; the target is assumed at rest.

    Footprints are rounded boxes ``(hx, hy, r)``: a box is ``(hx, hy, 0)``, a can ``(0, 0, R)``.

    Attributes:
      target_pose: (3,) ``x, y, yaw`` of the target object.
      target_shape: (3,) footprint of the target.
      obstacle_pose: (M, 3) poses of the other objects (M may be 0).
      obstacle_shape: (M, 3) footprints of the other objects.
      goal: (2,) goal of the target centre.
    """

    target_pose: jax.Array
    target_shape: jax.Array
    obstacle_pose: jax.Array
    obstacle_shape: jax.Array
    goal: jax.Array


# --------------------------------------------------------------------------- geometry

_TINY = 1e-12  # squared-norm floor below which a direction is undefined (m^2)


def _safe_norm(x: jax.Array) -> jax.Array:
    """Euclidean norm of ``x`` (d,) with a finite (zero) gradient at 0."""
    s = jnp.sum(x * x)
    ok = s > _TINY
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, s, 1.0)), 0.0)


def _smoothstep(t: jax.Array) -> jax.Array:
    """C1 ramp: 0 for t <= 0, 1 for t >= 1, ``3t^2 - 2t^3`` between."""
    t = jnp.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _perp(v: jax.Array) -> jax.Array:
    """``v`` (2,) rotated by +90 deg."""
    return jnp.stack([-v[1], v[0]])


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


def _axes(yaw: jax.Array) -> tuple[jax.Array, jax.Array]:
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
    e1, e2 = _axes(yaw)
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
    e1, e2 = _axes(yaw)
    # One of |d . e_i| is >= 1/sqrt(2), so the min is finite; the floor keeps the other so.
    a1 = jnp.maximum(jnp.abs(jnp.dot(direction, e1)), 1e-6)
    a2 = jnp.maximum(jnp.abs(jnp.dot(direction, e2)), 1e-6)
    return jnp.minimum(shape[0] / a1, shape[1] / a2) + shape[2]


def robot_footprint(robot: RobotState) -> tuple[jax.Array, jax.Array]:
    """The robot's footprint as a rounded box: ``pose (3,) = (x, y, yaw)``, ``shape (3,)``."""
    dtype = robot.pos.dtype
    half = jnp.zeros(2, dtype) if robot.half is None else jnp.asarray(robot.half, dtype)
    yaw = jnp.zeros((), dtype) if robot.yaw is None else jnp.asarray(robot.yaw, dtype)
    rounding = jnp.maximum(robot.radius - _safe_norm(half), 0.0)
    pose = jnp.concatenate([robot.pos, yaw[None]])
    return pose, jnp.concatenate([half, rounding[None]])


_SMAX_T = 0.005  # m: temperature of the conservative soft max in footprint_distance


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
    return _SMAX_T * (jnp.logaddexp(d_ab / _SMAX_T, d_ba / _SMAX_T) - np.log(2.0))


def _jet(fn, point, vel):
    """Value, gradient, rate and curvature term of the scalar map ``fn`` (2,) -> () along ``vel``.

    Returns:
      d (), grad (2,), ddot () = grad . vel, curv () = vel^T Hess vel (= Jdot qdot).
    """
    (d, g), (dd, hv) = jax.jvp(jax.value_and_grad(fn), (point,), (vel,))
    # Near a sharp corner the Hessian grows like 1/distance; the clip keeps it physical.
    curv = jnp.clip(jnp.dot(vel, hv), -_MAX_CURVATURE, _MAX_CURVATURE)
    return d, g, dd, curv


def _pair_jet(pose_a, vel, shape_a, pose_b, shape_b):
    """:func:`_jet` of :func:`footprint_distance` as footprint ``a`` translates with ``vel``."""
    fn = lambda p: footprint_distance(jnp.concatenate([p, pose_a[2:]]), shape_a, pose_b, shape_b)  # noqa: E731
    return _jet(fn, pose_a[:2], vel)


def _sdf_jet(point, vel, pose, shape):
    """Distance, gradient, rate and curvature term of :func:`footprint_sdf` along ``vel``.

    Returns:
      d (), grad (2,), ddot () = grad . vel, curv () = vel^T Hess vel (= Jdot qdot).
    """
    f = jax.value_and_grad(lambda p: footprint_sdf(p, pose, shape))
    (d, g), (dd, hv) = jax.jvp(f, (point,), (vel,))
    # Near a sharp corner the Hessian grows like 1/distance; the clip keeps it physical.
    curv = jnp.clip(jnp.dot(vel, hv), -_MAX_CURVATURE, _MAX_CURVATURE)
    return d, g, dd, curv


# --------------------------------------------------------------------------- leaves

_ATTRACTOR_SOFTNESS = 10.0  # 1/m: soft-normalisation length 1/alpha of the attractors
_ATTRACTOR_SIGMA = 0.1  # m: metric is isotropic within ~sigma of the goal
_METRIC_FLOOR = 0.05  # isotropic part of the attractor metric far from the goal
_FIELD_SOFTNESS = 1.0  # soft-normalisation of the dimensionless pushing field
_AVOID_ZMIN = 0.02  # distance floor as a fraction of avoid_range: caps the metric at ~48x
_V_OFF = 0.01  # m/s: avoidance metric is zero once receding faster than this
_V_APPROACH = 0.1  # m/s: approach speed at which the avoidance metric is fully on
_MAX_CURVATURE = 20.0  # m/s^2: cap on |Jdot qdot| of a distance map
_SIN_CONE_IN = float(np.sin(np.deg2rad(20.0)))  # fully "behind the target" inside this
_SIN_CONE_OUT = float(np.sin(np.deg2rad(35.0)))  # not at all beyond this (see _gates)
_CONTACT_NEAR = 0.02  # m clearance: contact gate fully on below
_CONTACT_FAR = 0.06  # m clearance: contact gate off above
_ORBIT_ANGLE = 0.5  # rad: orbit speed ramps to full beyond this angle from the push axis
_COS_FRONT = 0.7  # approach metric: push-axis only within ~45 deg of the front, full at the sides
_FIELD_REACH = 0.3  # m clearance: the pushing field's metric halves at this distance
_OFFSET_RAMP = float(np.deg2rad(5.0))  # turn at which the off-centre push is fully on
_GOAL_FALLBACK = (1.0, 0.0)  # push direction when the target sits on the goal
_FACE_HYSTERESIS = float(np.deg2rad(20.0))  # snap_direction keeps a face up to 45 + this
_DETOUR_MAX = float(np.deg2rad(25.0))  # largest detour turn of a robot that turns (disc,
# car): pushing with friction 0.5 drags the target at most atan(0.5) ~ 27 deg off the normal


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
    z = _safe_norm(v)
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
    s = soft_normalize(x, _ATTRACTOR_SOFTNESS)
    f = -gain * s - damping * xd
    b = jnp.exp(-jnp.sum(x * x) / (2.0 * _ATTRACTOR_SIGMA**2))
    eye = jnp.eye(x.shape[0], dtype=x.dtype)
    M = scale * ((1.0 - b) * jnp.outer(s, s) + (b + _METRIC_FLOOR) * eye)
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
    z = jnp.maximum(d / reach, _AVOID_ZMIN)
    near = jnp.maximum(1.0 - z, 0.0)
    w = near * near / z
    u = _smoothstep((_V_OFF - dd) / (_V_OFF + _V_APPROACH))
    f = gain * near * near - damping * near * jnp.minimum(dd, 0.0)
    return f, scale * w * u


def push_field(local: jax.Array, h: jax.Array, a: jax.Array) -> jax.Array:
    """The paper's local pushing field in the target frame, divided by ``h^2``.

    ``v = (a1 x^2 - a2 y^2 - a3 h^2, a4 x y) / h^2`` with ``h = m / 2`` (half the mean
    footprint size) and x along the target-to-goal direction. With all ``a_i = 1``:

    * fixed points at ``(-h, 0)`` (a stable node: the push position) and ``(h, 0)``
      (unstable);
    * from the sides ``vx = -y^2 - h^2 < 0`` sweeps points backward, and behind the target
      (``x < 0``) ``vy = x y`` pulls them onto the -x axis, then along it toward ``x = -h``;
      a robot of radius ``r`` in contact at ``x = -(h + r)`` sees ``vx > 0``: it pushes;
    * in front (``x > h``, ``y ~ 0``) ``vx > 0`` and ``vy`` has the sign of ``y``: the flow
      runs away from the target and from the axis. This front region is why
      :func:`rmp_accel` adds the approach attractor, the orbit leaf and target avoidance.

    Args:
      local: (2,) point in the target frame (m).
      h: () half of the target's mean footprint size (m).
      a: (4,) coefficients ``a1..a4``.

    Returns:
      (2,) dimensionless field (m/s per m^2 times ``h^2``); it grows quadratically, so
      callers soft-normalise it.
    """
    xs, ys = local[0] / h, local[1] / h
    return jnp.stack([a[0] * xs * xs - a[1] * ys * ys - a[2], a[3] * xs * ys])


# --------------------------------------------------------------------------- resolution

_PINV_RTOL = 1e-6  # relative eigenvalue cutoff of the 2x2 pseudo-inverse (float32)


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
    full = det > _PINV_RTOL * tr * tr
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


def _sum_pullbacks(groups):
    """Sum the pullbacks of leaf groups ``(J, f, M, Jdq)`` of different task dimensions."""
    parts = [pullback(*g) for g in groups]
    A = sum(p[0] for p in parts)
    b = sum(p[1] for p in parts)
    return A, b


def _leaf2(f, M):
    """A 2-D leaf with identity Jacobian, as a group of one."""
    eye = jnp.eye(2, dtype=f.dtype)
    return eye[None], f[None], M[None], None


def _leaves1(grad, f, m, curv):
    """L 1-D leaves ``grad (L, 2), f (L,), m (L,), curv (L,)`` as a group."""
    return grad[:, None, :], f[:, None], m[:, None, None], curv[:, None]


def _obstacle_group(pose, shape, vel, obstacle_pose, obstacle_shape, margin, scale, w):
    """Avoidance leaves of a footprint ``(pose, shape)`` moving with ``vel`` vs each obstacle.

    Distance = :func:`footprint_distance` - margin (M leaves).
    """
    jet = jax.vmap(_pair_jet, in_axes=(None, None, None, 0, 0))
    d, g, dd, curv = jet(pose, vel, shape, obstacle_pose, obstacle_shape)  # (M,), (M, 2), ...
    leaf = jax.vmap(distance_avoidance, in_axes=(0, 0, None, None, None, None))
    f, m = leaf(d - margin, dd, scale, w["avoid_gain"], w["avoid_damping"], w["avoid_range"])
    return _leaves1(g, f, m, curv)


def _damping_group(vel, w):
    eye = jnp.eye(2, dtype=vel.dtype)
    return _leaf2(-w["damping_gain"] * vel, w["damping_scale"] * eye)


# --------------------------------------------------------------------------- fields


def navigation_accel(
    robot: RobotState,
    goal: jax.Array,
    obstacle_pose: jax.Array,
    obstacle_shape: jax.Array,
    weights: jax.Array,
) -> jax.Array:
    """Point-to-goal field: approach attractor + obstacle avoidance + damping, no target.

    Uses the ``approach_*``, ``obstacle_*``, ``avoid_*`` and ``damping_*`` weights; useful for
    moving the pusher to a pose and as the tested core of :func:`rmp_accel`.

    Args:
      robot: the pusher.
      goal: (2,) where its position should go.
      obstacle_pose: (M, 3), M may be 0.
      obstacle_shape: (M, 3).
      weights: (W,), see :data:`WEIGHT_NAMES`.

    Returns:
      (2,) acceleration (m/s^2), not clipped.
    """
    w = _unpack(weights)
    p, v = robot.pos, robot.vel
    f_att, M_att = goal_attractor(
        p - goal, v, w["approach_gain"], w["approach_damping"], w["approach_scale"]
    )
    pose_r, shape_r = robot_footprint(robot)
    groups = [
        _leaf2(f_att, M_att),
        _obstacle_group(
            pose_r,
            shape_r,
            v,
            obstacle_pose,
            obstacle_shape,
            w["obstacle_margin"],
            w["obstacle_scale"],
            w,
        ),
        _damping_group(v, w),
    ]
    return solve_metric(*_sum_pullbacks(groups))


def _gates(rel: jax.Array, u: jax.Array, clearance: jax.Array, reach: jax.Array, slack):
    """Gates of the pushing state, for the robot at ``rel`` (2,) from the push centre.

    "Behind the target" is measured from the push axis, not as an angle at the target
    centre: the robot's offset across ``u`` is compared with ``reach`` (the distance from
    the push centre to the pre-push point), so a long robot beside a corner of the target
    is not taken for one lined up behind it. For two discs this is the angular cone. A
    robot wider than the target (across ``u``) may sit off the axis by the difference,
    ``slack``: its face still covers the target's.

    Returns:
      g_cone () (1 within ``slack + reach sin 20deg`` of the push axis and at least
      ``reach / 2`` behind the push centre, 0 beyond ``slack + reach sin 35deg`` or in front
      of it),
      g_push () = g_cone * g_contact (contact: clearance below 2 cm, off above 6 cm),
      cos_behind () cosine of the angle between robot - target and -u.
    """
    rho = _safe_norm(rel)
    along = -jnp.dot(rel, u)
    cos_behind = along / jnp.maximum(rho, 1e-6)
    across = jnp.abs(jnp.dot(rel, _perp(u))) - slack
    g_lat = _smoothstep((reach * _SIN_CONE_OUT - across) / (reach * (_SIN_CONE_OUT - _SIN_CONE_IN)))
    g_cone = g_lat * _smoothstep(along / (0.5 * reach))
    g_contact = 1.0 - _smoothstep((clearance - _CONTACT_NEAR) / (_CONTACT_FAR - _CONTACT_NEAR))
    return g_cone, g_cone * g_contact, cos_behind


def push_frame(scene: SceneState) -> jax.Array:
    """Unit push direction ``u`` (2,) from the target centre to the goal ((1, 0) if on it)."""
    to_goal = scene.goal - scene.target_pose[:2]
    n = _safe_norm(to_goal)
    fallback = jnp.asarray(_GOAL_FALLBACK, to_goal.dtype)
    return jnp.where(n > 1e-6, to_goal / jnp.maximum(n, 1e-6), fallback)


def push_direction(
    scene: SceneState, sweep: jax.Array, margin: jax.Array, gain: jax.Array, side: jax.Array
) -> jax.Array:
    """Push direction ``u`` (2,): toward the goal, or round the obstacles blocking the way.

    Each obstacle ``i`` is a disc of radius ``R_i = sweep + rho_i + margin`` in the space of
    the target centre (``rho_i`` its bounding radius, ``sweep`` the half-width swept by the
    target: :func:`rmp_accel` passes its support distance across the goal direction). It blocks the straight push when the segment from the target centre
    ``c`` to the goal enters the disc; seen from ``c`` at bearing ``alpha_i`` from the goal
    direction and distance ``d_i``, its tangents are at ``alpha_i +- beta_i``,
    ``beta_i = asin(min(R_i / d_i, 1))``. Going left must clear every blocking disc,
    ``psi_L = max_i (alpha_i + beta_i)``, going right ``psi_R = min_i (alpha_i - beta_i)``;
    the side is left when ``psi_L + psi_R < side (psi_L - psi_R)``, i.e. the shorter way
    round for ``side = 0`` and always left (right) for ``side = +1 (-1)``. ``u`` is the goal
    direction turned by ``gain * psi``, clipped to +-25 deg (a flat pusher with friction 0.5
    drags the target at most ~27 deg off its face normal): with ``gain = 1`` it points along
    the tangent, the first leg of the shortest path round the disc, and as the target goes
    round the obstacle the detour unwinds by itself. A blocking weight fades in over the outer
    quarter of each disc, and out where the goal itself lies within the disc (the detour
    cannot end there), so ``u`` is continuous except where the side flips. (This is the
    direction of a robot that turns; :func:`rmp_accel` snaps it for the flat pusher.)

    Args:
      scene: target, obstacles (M, 3) and goal (M may be 0).
      sweep: () half-width swept by the pushed target (m).
      margin: () clearance added to each disc (m).
      gain: () fraction of the tangent detour.
      side: () side bias in [-1, 1].

    Returns:
      (2,) unit vector; :func:`push_frame` when nothing blocks (or M = 0).
    """
    return _detour(scene, sweep, margin, gain, side)[0]


def _wrap(a: jax.Array) -> jax.Array:
    """Angle ``a`` wrapped to [-pi, pi)."""
    return jnp.mod(a + jnp.pi, 2.0 * jnp.pi) - jnp.pi


def snap_direction(
    u: jax.Array,
    yaw: jax.Array,
    limit: jax.Array,
    facing: jax.Array | None = None,
    turn: jax.Array | None = None,
) -> jax.Array:
    """A push direction that a box robot keeping its ``yaw`` can make, close to ``u`` (2,).

    Such a robot pushes through one of its four faces, and friction (``mu`` between bumper
    and object) drags the object at most ``atan(mu)`` off that face's normal; a push
    direction further off slides the object along the face. So the result is a face normal
    turned toward ``u`` by at most ``limit``: ``u`` itself when it is within ``limit`` of
    the face's normal. The face is the nearest to ``u``; with ``facing`` (the direction
    from the robot to the object) the face already looking at the object is kept while
    ``u`` is within 45 + 20 deg of its normal, so that a push does not flip between two
    faces, the robot going round the object each time, as ``u`` wavers about a diagonal.

    With a detour's ``turn`` (rad, + to the left; ``u`` is then the tangent direction round
    the obstacles, the least turn that clears them) the rule is one-sided, with the face
    looking at the object as memory: while ``u`` lies between that face's normal and
    ``limit`` beyond it (in the sense of the turn) the push follows ``u``; where ``u`` needs
    more, the next face round pushes along its normal (a side-step, square to the current
    push); and a face that is turned further than ``u`` keeps pushing along its normal
    until ``u`` is back at the previous face's normal, where that face takes over. The
    side-step thus goes on until a push along the previous face's normal clears the
    obstacles, and the detour does not chatter between two faces.

    Args:
      u: (2,) unit push direction.
      yaw: () yaw of the robot's box.
      limit: () largest angle off a face normal (rad), below 45 deg.
      facing: (2,) or None.
      turn: () or None; used with ``facing``.

    Returns:
      (2,) unit vector.
    """
    e1, e2 = _axes(yaw)
    a = jnp.arctan2(jnp.dot(u, e2), jnp.dot(u, e1))  # angle in the box frame
    quarter = 0.5 * jnp.pi
    q = jnp.round(a / quarter) * quarter  # nearest face normal
    if facing is not None:
        f = jnp.arctan2(jnp.dot(facing, e2), jnp.dot(facing, e1))
        qf = jnp.round(f / quarter) * quarter  # the face looking at the object
        keep = jnp.abs(_wrap(a - qf)) < quarter / 2 + _FACE_HYSTERESIS
        q = jnp.where(keep, qf, q)
        t = q + jnp.clip(_wrap(a - q), -limit, limit)
        if turn is not None:
            sense = jnp.where(turn >= 0.0, 1.0, -1.0)
            d = sense * _wrap(a - qf)  # turn still needed beyond the facing face's normal
            t_detour = jnp.where(
                d > limit,
                qf + sense * quarter,  # side-step with the next face
                jnp.where(
                    d > -quarter,
                    qf + sense * jnp.clip(d, 0.0, limit),  # this face (normal, or toward u)
                    qf - sense * quarter + sense * jnp.clip(d + quarter, -limit, limit),
                ),
            )
            t = jnp.where(jnp.abs(turn) > 1e-6, t_detour, t)
    else:
        t = q + jnp.clip(a - q, -limit, limit)
    return jnp.cos(t) * e1 + jnp.sin(t) * e2


def _detour(scene, sweep, margin, gain, side, clip=True, u0=None):
    """:func:`push_direction` and its turn ``psi`` () (rad, + to the left).

    ``u0``: :func:`push_frame` of ``scene``, where the caller has it already.
    """
    u0 = push_frame(scene) if u0 is None else u0
    if scene.obstacle_pose.shape[0] == 0:
        return u0, jnp.zeros((), u0.dtype)
    c = scene.target_pose[:2]
    to_goal = scene.goal - c
    L = _safe_norm(to_goal)
    n0 = _perp(u0)
    o = scene.obstacle_pose[:, :2] - c[None, :]  # (M, 2)
    s, e = o @ u0, o @ n0  # (M,) along and across the goal direction
    d = jnp.sqrt(s * s + e * e + 1e-12)
    oh = scene.obstacle_shape
    rho = jnp.sqrt(oh[:, 0] ** 2 + oh[:, 1] ** 2) + oh[:, 2]  # (M,) bounding radii
    R = sweep + rho + margin
    alpha = jnp.arctan2(e, s)
    beta = jnp.arcsin(jnp.clip(R / d, 0.0, 1.0))
    # Distance from the obstacle centre to the segment c -> goal.
    t = jnp.clip(s / jnp.maximum(L, 1e-6), 0.0, 1.0)
    gap = jnp.sqrt((s - t * L) ** 2 + e * e + 1e-12)
    # Where the goal lies within the disc no detour can end: fade out between touching
    # (target and obstacle bounds) and the disc's radius.
    touch = jnp.sqrt(scene.target_shape[0] ** 2 + scene.target_shape[1] ** 2)
    touch = touch + scene.target_shape[2] + rho
    goal_gap = jnp.sqrt(jnp.sum((scene.goal[None, :] - scene.obstacle_pose[:, :2]) ** 2, -1))
    reachable = _smoothstep((goal_gap - touch) / jnp.maximum(R - touch, 1e-6))
    w = (jnp.abs(alpha) < beta) * _smoothstep(4.0 * (R - gap) / R) * reachable  # (M,)
    psi_l = jnp.max(w * (alpha + beta))  # >= 0: blocked discs have |alpha| < beta
    psi_r = jnp.min(w * (alpha - beta))  # <= 0
    left = psi_l + psi_r < side * (psi_l - psi_r)
    psi = gain * jnp.where(left, psi_l, psi_r)
    if clip:
        psi = jnp.clip(psi, -_DETOUR_MAX, _DETOUR_MAX)
    return jnp.cos(psi) * u0 + jnp.sin(psi) * n0, psi


_RS_STAGE = 0.05  # m: a car aims this far behind the pre-push pose until lined up (g_line)
_RS_SAMPLES = 16  # poses per Reeds–Shepp word checked for collisions
_RS_BRAKE = 1.0  # m/s^2: deceleration planned into a cusp and into the pre-push pose
_RS_COLLISION_COST = 10.0  # m of path charged to a word that collides along its whole length
_RS_FINAL = 0.02  # m: the path's last stretch may touch the target (it may end in contact)
_RS_GEAR = 0.05  # m: charge to a word that starts against the car's motion, on top of braking
_RS_SKIP = 0.01  # m: a first segment this short counts as done (the cusp is reached)
_RS_CREEP = 0.05  # m/s: least approach speed, so that the car reaches each cusp
_LINE_ACROSS_IN = 0.02  # m: a car is lined up within this of the push axis (beyond slack)
_LINE_ACROSS_OUT = 0.05  # m: and not beyond this
_LINE_COS_IN = float(np.cos(np.deg2rad(15.0)))  # and with its heading within this of u
_LINE_COS_OUT = float(np.cos(np.deg2rad(25.0)))
_LINE_AHEAD = 0.1  # m: and not past the contact pose by more than this


def _rear_axle_pose(robot: RobotState) -> tuple[jax.Array, jax.Array]:
    """A car's heading ``h`` (2,) and rear-axle pose ``(x, y, yaw)`` (3,), ``robot.axle`` behind."""
    h = jnp.stack([jnp.cos(robot.yaw), jnp.sin(robot.yaw)])
    return h, jnp.concatenate([robot.pos - robot.axle * h, robot.yaw[None]])


def car_approach(robot: RobotState, scene: SceneState, p_pre: jax.Array, u: jax.Array, slack, w):
    """Approach leaf of a car-like robot: drive a Reeds–Shepp path to the pre-push pose.

    A car cannot move its control point sideways (its reachable point velocities are a
    narrow cone round the heading), so a point attractor toward ``p_pre`` either turns it
    the wrong way or leaves it crawling on full lock. What the push needs is the pre-push
    *pose*: the control point at ``p_pre`` with the heading along ``u``. Among the
    Reeds–Shepp words from the rear axle's pose to that pose (:mod:`rmpc_jax.reeds_shepp`,
    turning radius ``robot.turn_radius``), the leaf takes the shortest after charging each
    the fraction of its length along which the car's footprint (three discs of its
    half-width along the heading) overlaps an obstacle (``obstacle_margin`` added) or the
    target (except over its last ``_RS_FINAL``, which may end in contact), ``_RS_COLLISION_COST``
    metres for a word that collides throughout, and a word that starts in the gear opposite
    to the car's motion twice its stopping distance ``v^2 / (2 _RS_BRAKE)`` plus ``_RS_GEAR``,
    which also settles near-ties between words of opposite first gears. First segments
    shorter than ``_RS_SKIP`` count as driven. Re-planned at every call, the first segment is a
    feedback law (the shortest-path synthesis of Souères & Laumond 1996): its gear and
    curvature ``kappa`` give the desired control-point velocity
    ``w_des = s gear (h + b kappa n)`` (``h, n`` heading and its normal, ``b`` = ``robot.axle``),
    at the approach speed ``approach_gain / approach_damping`` braked at ``_RS_BRAKE`` into
    the next cusp or the pose. The leaf tracks it, ``f = approach_damping (w_des - v)``,
    with the isotropic metric ``approach_scale I``; the robot's mapping turns the resolved
    acceleration into speed and steering.

    The car is *lined up* (``g_line``) when its rear axle is behind the pose's (fading out
    over ``_LINE_AHEAD`` past it), within
    ``slack + _LINE_ACROSS_IN`` of the push axis (off beyond ``slack + _LINE_ACROSS_OUT``) and
    with its heading within ``_LINE_COS_IN`` of ``u`` (off beyond ``_LINE_COS_OUT``); from
    there a forward push with the flat bumper works. The pushing field cannot steer a car
    onto the line, so the push gates of :func:`rmp_accel` take ``g_line``. Until it is lined
    up the path aims ``_RS_STAGE (1 - g_line)`` behind the pose, so that it ends in a straight
    run clear of the target's corners; the re-plan of an exact pose is poorly conditioned
    near it (short words of opposite gears), and the staged pose keeps the car from
    shuffling at contact.

    Args:
      robot: with ``yaw``, ``half``, ``turn_radius`` and ``axle``.
      scene: target and obstacles (for the collision charge).
      p_pre: (2,) pre-push point of the control point, in contact.
      u: (2,) unit push direction (the pose's heading).
      slack: () how far a bumper wider than the target may sit off the push axis (m).
      w: unpacked weights.

    Returns:
      ``(f (2,), M (2, 2), g_line ())``.
    """
    radius, b = robot.turn_radius, robot.axle
    h, start = _rear_axle_pose(robot)
    heading = jnp.arctan2(u[1], u[0])[None]
    # Lined up: behind the contact pose, heading and offset across u within tolerance
    # (``slack``: how far a bumper wider than the target may sit off the axis).
    contact = p_pre - b * u
    rel = start[:2] - contact
    across = jnp.abs(rel[0] * u[1] - rel[1] * u[0]) - slack
    cos_head = jnp.dot(h, u)
    g_line = (
        _smoothstep((_LINE_ACROSS_OUT - across) / (_LINE_ACROSS_OUT - _LINE_ACROSS_IN))
        * _smoothstep((cos_head - _LINE_COS_OUT) / (_LINE_COS_IN - _LINE_COS_OUT))
        * _smoothstep((_LINE_AHEAD - jnp.dot(rel, u)) / _LINE_AHEAD)
    )
    # Until then it aims _RS_STAGE further back, so that its path ends in a straight run.
    goal = jnp.concatenate([p_pre - (b + _RS_STAGE * (1.0 - g_line)) * u, heading])
    words = reeds_shepp.candidates(start, goal, radius)  # (C,) words
    finite = jnp.isfinite(words.length)
    safe = reeds_shepp.Path(words.kinds, jnp.where(finite[:, None], words.lengths, 0.0),
                            jnp.where(finite, words.length, 0.0))  # fmt: skip
    poses = jax.vmap(reeds_shepp.sample_poses, (None, 0, None, None))(
        start, safe, radius, _RS_SAMPLES
    )  # (C, S, 3) rear-axle poses
    half_len, half_w = robot.half[0], robot.half[1]
    heading = jnp.stack([jnp.cos(poses[..., 2]), jnp.sin(poses[..., 2])], -1)  # (C, S, 2)
    offsets = jnp.stack([b - (half_len - half_w), b, b + (half_len - half_w)])  # (3,)
    discs = poses[..., None, :2] + offsets[None, None, :, None] * heading[..., None, :]  # (C, S, 3, 2)
    obj_pose = jnp.concatenate([scene.target_pose[None], scene.obstacle_pose])  # (N, 3)
    obj_shape = jnp.concatenate([scene.target_shape[None], scene.obstacle_shape])
    sdf = jax.vmap(footprint_sdf, (None, 0, 0), -1)
    dist = jax.vmap(jax.vmap(jax.vmap(sdf, (0, None, None)), (0, None, None)), (0, None, None))(
        discs, obj_pose, obj_shape
    )  # (C, S, 3, N)
    dist = jnp.min(dist, axis=2)  # (C, S, N)
    frac = (jnp.arange(_RS_SAMPLES) + 0.5) / _RS_SAMPLES
    final = frac[None, :] * words.length[:, None] > words.length[:, None] - _RS_FINAL  # (C, S)
    margin = jnp.concatenate([jnp.zeros(1), jnp.full(obj_pose.shape[0] - 1, w["obstacle_margin"])])
    hit = dist < half_w + margin[None, None, :]
    hit = hit.at[:, :, 0].set(hit[:, :, 0] & ~final)
    cost = words.length + _RS_COLLISION_COST * jnp.mean(jnp.any(hit, -1), -1)
    # A word that starts in the other gear first has to stop: the car runs on for
    # v^2 / (2 a) while braking and comes back, so charge twice that. With the car's own
    # momentum this also breaks the near-ties between words of opposite first gears.
    v_along = jnp.dot(robot.vel, h)
    gears, kinds, runs = jax.vmap(lambda p: reeds_shepp.first_move(p, _RS_SKIP))(safe)  # (C,)
    against = gears * v_along < -0.01  # m/s
    cost = cost + jnp.where(against, v_along**2 / _RS_BRAKE + _RS_GEAR, 0.0)
    i = jnp.argmin(jnp.where(finite, cost, jnp.inf))
    gear, kind, run = gears[i], kinds[i], runs[i]
    speed = jnp.minimum(
        w["approach_gain"] / w["approach_damping"],
        jnp.maximum(jnp.sqrt(2.0 * _RS_BRAKE * run), _RS_CREEP),
    )
    w_des = gear * speed * (h + (b * kind / radius) * _perp(h))
    f = w["approach_damping"] * (w_des - robot.vel)
    return f, w["approach_scale"] * jnp.eye(2, dtype=f.dtype), g_line


def approach_distance(robot: RobotState, scene: SceneState) -> jax.Array:
    """How far the robot is from pushing straight toward the goal (m), for reward shaping.

    The distance from the robot to the pre-push pose of the straight push (push direction
    :func:`push_frame`, no detour, no weights): for a robot that turns
    (``robot.turn_radius``) the length of the shortest Reeds–Shepp path from its rear axle
    to the pose lined up behind the target (:mod:`rmpc_jax.reeds_shepp`), otherwise the
    Euclidean distance of its control point to the pre-push point. It ignores obstacles;
    RMPC uses ``-shaping * approach_distance`` as a potential (``planners.rmpc``).

    Returns:
      () distance, finite for any finite input.
    """
    u = push_frame(scene)
    pose_r, shape_r = robot_footprint(robot)
    behind = ray_distance(-u, scene.target_shape, scene.target_pose[2])
    if robot.turn_radius is None:
        p_pre = scene.target_pose[:2] - u * (behind + ray_distance(u, shape_r, pose_r[2]))
        return _safe_norm(robot.pos - p_pre)
    _, start = _rear_axle_pose(robot)
    rear = scene.target_pose[:2] - u * (behind + robot.half[0] + robot.axle)
    goal = jnp.concatenate([rear, jnp.arctan2(u[1], u[0])[None]])
    return reeds_shepp.shortest_path(start, goal, robot.turn_radius).length


def rmp_accel(robot: RobotState, scene: SceneState, weights: jax.Array) -> jax.Array:
    """The pushing RMPflow: acceleration of the pusher for one robot, scene and weight vector.

    Pure and shape-static (jit it; vmap it over K weight vectors and S scenes of the same M).
    See the module docstring for the leaves and :data:`WEIGHT_NAMES` for the weights.

    Args:
      robot: the pusher (pos (2,), vel (2,), radius (), footprint ``half`` (2,), ``yaw`` ()).
      scene: target, obstacles (M, 3) and goal.
      weights: (W,).

    Returns:
      (2,) acceleration (m/s^2), not clipped; finite for any finite input.
    """
    w = _unpack(weights)
    p, v, rp = robot.pos, robot.vel, robot.radius
    pose_r, shape_r = robot_footprint(robot)
    c = scene.target_pose[:2]
    hx, hy, hr = scene.target_shape[0], scene.target_shape[1], scene.target_shape[2]
    h = 0.5 * (hx + hy) + hr  # m / 2, half the mean footprint size
    # Half-width the target sweeps as it is pushed toward the goal: its support across u0.
    u0 = push_frame(scene)
    sweep = support_distance(_perp(u0), scene.target_shape, scene.target_pose[2])
    # Push direction: toward the goal, or along a tangent round the obstacles in the way.
    u, psi = _detour(
        scene, sweep, w["detour_margin"], w["detour_gain"], w["detour_side"],
        clip=not robot.faces, u0=u0,
    )  # fmt: skip
    if robot.faces:  # a push direction the faces can make
        u = snap_direction(u, pose_r[2], w["push_max"], facing=c - p, turn=psi)
    u_perp = _perp(u)
    # During a detour the flat bumper, wider than the target's back face, pushes off-centre,
    # shifted away from the obstacles (toward the turn) by a fraction of its spare width, so
    # that it does not sweep wider than the target on the obstacles' side. The push geometry
    # (p_pre, cone, field, orbit) is built round the shifted centre c_v.
    spare = support_distance(u_perp, shape_r, pose_r[2]) - support_distance(
        u_perp, scene.target_shape, scene.target_pose[2]
    )
    toward = jnp.clip(psi / _OFFSET_RAMP, -1.0, 1.0)
    # The shift runs along the robot's lateral axis e_r (its bumper face), not across u: the
    # bumper then slides along the face it pushes and stays in contact at p_pre.
    e_r = _axes(pose_r[2])[1]
    c_v = c + (w["push_offset"] * jnp.maximum(spare, 0.0) * toward * jnp.dot(e_r, u_perp)) * e_r
    rel = p - c_v
    local = jnp.stack([jnp.dot(rel, u), jnp.dot(rel, u_perp)])
    # Footprint-to-footprint clearance (0 in face contact, whatever the footprints' sizes).
    clearance, n_t, dd_t, curv_t = _pair_jet(
        pose_r, v, shape_r, scene.target_pose, scene.target_shape
    )
    # Approach: robot -> pre-push point; off while pushing so it never holds the robot back.
    # In front of the target the straight line to p_pre runs through it, and the attractor's
    # sideways pull toward that line, against a flat face, would be a trap; there its metric
    # keeps only the push-axis component and the orbit leaf picks the way round.
    # p_pre is where the two footprints' boundaries meet on the push axis (ray distances of
    # the target along -u and of the robot along u): at or inside contact, for any yaws.
    reach_r = ray_distance(u, shape_r, pose_r[2])
    reach = ray_distance(-u, scene.target_shape, scene.target_pose[2]) + reach_r
    p_pre = c_v - u * reach
    g_cone, g_push, cos_behind = _gates(rel, u, clearance, reach, jnp.maximum(spare, 0.0))
    g_place = g_cone  # behind the target, whatever the heading (robot-vs-target avoidance)
    if robot.turn_radius is None:
        f_app, M_app = goal_attractor(
            p - p_pre, v, w["approach_gain"], w["approach_damping"], w["approach_scale"]
        )
        g_front = _smoothstep(-cos_behind / _COS_FRONT)
        M_axis = jnp.dot(u, M_app @ u) * jnp.outer(u, u)
        M_app = (1.0 - g_push) * ((1.0 - g_front) * M_app + g_front * M_axis)
    else:  # a car: the pre-push pose, by Reeds–Shepp paths
        # Its control point arrives lined up, so its reach along u is its half-length.
        # The push gates also need it lined up as a car (heading and offset, g_line); the
        # approach drives it on until contact, then the pushing field alone.
        p_pose = c_v - u * (reach - reach_r + robot.half[0])
        f_app, M_app, g_line = car_approach(robot, scene, p_pose, u, jnp.maximum(spare, 0.0), w)
        g_cone, g_push = g_line * g_cone, g_line * g_push
        M_app = (1.0 - g_push) * M_app

    # Goal: the carried target -> goal (Jacobian I, target velocity = robot velocity).
    # The goal it sees is turned with the push direction (same distance, along u).
    to_goal = scene.goal - c
    f_goal, M_goal = goal_attractor(
        -_safe_norm(to_goal) * u, v, w["goal_gain"], w["approach_damping"], 1.0
    )
    M_goal = w["goal_scale"] * g_push * M_goal

    # Pushing field: desired velocity, soft-normalised, slowing down as the target nears the
    # goal so that the push does not overshoot. Its metric is isotropic, so the task-space
    # rotation to the target frame drops out of the pullback.
    a = jnp.stack([w["field_a1"], w["field_a2"], w["field_a3"], w["field_a4"]])
    # The field sees the robot as the disc of its bounding radius behind its leading edge on
    # the push axis (the robot itself, for a disc): its push at contact does not depend on
    # how thin the pusher is along u.
    local_f = local + jnp.stack([reach_r - rp, jnp.zeros_like(rp)])
    vf = soft_normalize(push_field(local_f, h, a), _FIELD_SOFTNESS)
    slow = _safe_norm(soft_normalize(to_goal, _ATTRACTOR_SOFTNESS))
    v_des = w["field_speed"] * slow * (vf[0] * u + vf[1] * u_perp)
    eye = jnp.eye(2, dtype=p.dtype)
    f_field = w["track_gain"] * (v_des - v)
    locality = 1.0 / (1.0 + (jnp.maximum(clearance, 0.0) / _FIELD_REACH) ** 2)
    M_field = w["field_scale"] * locality * eye
    if robot.turn_radius is not None:  # a car follows its path until lined up behind
        M_field = g_cone * M_field

    # Orbit: tangential speed toward the push axis behind the target, the short way round.
    # phi is the signed angle from -u to rel; its jump at the front (phi = +-pi) is a split
    # line, not a trap: both sides move away from it. The tangent is frozen (Jdot = 0).
    phi = jnp.arctan2(-local[1], -local[0])
    t_hat = _perp(rel / jnp.maximum(_safe_norm(rel), 1e-6))
    v_t = -w["orbit_speed"] * jnp.clip(phi / _ORBIT_ANGLE, -1.0, 1.0)
    f_orb = w["track_gain"] * (v_t - jnp.dot(t_hat, v))
    m_orb = w["orbit_scale"] * (1.0 - g_cone)
    if robot.turn_radius is not None:  # the car's path already goes round the target
        m_orb = jnp.zeros_like(m_orb)

    # Robot vs target: off inside the push cone, where touching the target is the point.
    f_tgt, m_tgt = distance_avoidance(
        clearance - w["target_margin"],
        dd_t,
        w["target_scale"],
        w["avoid_gain"],
        w["avoid_damping"],
        w["avoid_range"],
    )
    m_tgt = (1.0 - g_place) * m_tgt

    groups = [
        _leaf2(f_app, M_app),
        _leaf2(f_goal, M_goal),
        _leaf2(f_field, M_field),
        _leaves1(
            jnp.stack([t_hat, n_t]),
            jnp.stack([f_orb, f_tgt]),
            jnp.stack([m_orb, m_tgt]),
            jnp.stack([jnp.zeros_like(curv_t), curv_t]),
        ),
        _obstacle_group(
            pose_r,
            shape_r,
            v,
            scene.obstacle_pose,
            scene.obstacle_shape,
            w["obstacle_margin"],
            w["obstacle_scale"],
            w,
        ),
        # Target vs obstacles, target carried rigidly: its position moves with the robot's.
        _obstacle_group(
            scene.target_pose,
            scene.target_shape,
            v,
            scene.obstacle_pose,
            scene.obstacle_shape,
            w["carried_margin"],
            g_push * w["carried_scale"],
            w,
        ),
        _damping_group(v, w),
    ]
    return solve_metric(*_sum_pullbacks(groups))
