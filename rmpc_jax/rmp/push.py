"""Where to push from: the push direction, its face snapping and detour, the push gates and field.

The push direction ``u`` is the unit vector from the target to the goal (:func:`push_frame`)
unless obstacles block that straight push; then :func:`push_direction` (:func:`detour`)
turns it toward a tangent of the blocking obstacles (inflated by the half-width the target
sweeps and ``detour_margin``), to the side picked by the geometry and the ``detour_side``
bias, by the fraction ``detour_gain`` of the tangent angle. Sampling ``detour_side`` and
``detour_gain`` gives RMPC detours to either side and the straight push among its
candidates; the approach, orbit, gates and field all follow ``u``, so they re-position the
pusher as the detour turns and unwinds.

A robot that turns (a disc, the RC car) takes at most :data:`~rmpc_jax.rmp.tuning.DETOUR_MAX`
(25 deg) of that turn. The flat pusher (``RobotState.faces``) keeps its yaw and pushes
through one of its four faces; friction at the bumper cannot drag the object sideways (the
MJX table friction acts on each planar joint separately, so any sideways motion needs the
full ``mu m g``), so :func:`snap_direction` turns ``u`` to within ``push_max`` of a face
normal, keeping the face that already looks at the target; a detour that needs more than
that side-steps the target with the next face round (pushes it square to the goal
direction) until a push along the first face clears the obstacles. During a detour the
bumper pushes off-centre: the push geometry (:func:`push_geometry`) is built round ``c_v``,
the target centre shifted along the bumper (toward the turn) by ``push_offset`` of its spare
width (its half-width across ``u`` less the target's), so the bumper does not sweep into the
obstacle.

"Pushing" is the smooth gate ``g_push = g_cone * g_contact`` of :func:`push_gates`: the robot
is lined up behind the target (its offset from the push axis within ``sin 20-35 deg`` of the
pre-push distance, plus the bumper's spare width) and within 6 cm of contact (footprint to
footprint).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from rmpc_jax.rmp.geometry import frame_axes, ray_distance, support_distance
from rmpc_jax.rmp.state import RobotState, SceneState
from rmpc_jax.rmp.tuning import (
    CONTACT_FAR,
    CONTACT_NEAR,
    DETOUR_MAX,
    FACE_HYSTERESIS,
    GOAL_FALLBACK,
    OFFSET_RAMP,
    SIN_CONE_IN,
    SIN_CONE_OUT,
)
from rmpc_jax.vec import perp, safe_norm, smoothstep, wrap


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
      :func:`~rmpc_jax.rmp.rmp_accel` adds the approach attractor, the orbit leaf and target
      avoidance.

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


def push_frame(scene: SceneState) -> jax.Array:
    """Unit push direction ``u`` (2,) from the target centre to the goal ((1, 0) if on it)."""
    to_goal = scene.goal - scene.target_pose[:2]
    n = safe_norm(to_goal)
    fallback = jnp.asarray(GOAL_FALLBACK, to_goal.dtype)
    return jnp.where(n > 1e-6, to_goal / jnp.maximum(n, 1e-6), fallback)


def detour(scene, sweep, margin, gain, side, clip=True, u0=None):
    """:func:`push_direction` and its turn ``psi`` (rad, + to the left) from the goal direction.

    Args:
      scene: target, obstacles (M, 3) and goal (M may be 0).
      sweep: () half-width swept by the pushed target (m).
      margin: () clearance added to each obstacle disc (m).
      gain: () fraction of the tangent detour.
      side: () side bias in [-1, 1].
      clip: static; clip ``psi`` to +-:data:`~rmpc_jax.rmp.tuning.DETOUR_MAX` (a robot that
        turns); False for the flat pusher, whose direction :func:`snap_direction` limits.
      u0: (2,) :func:`push_frame` of ``scene``, where the caller has it already.

    Returns:
      ``(u (2,), psi ())``.
    """
    u0 = push_frame(scene) if u0 is None else u0
    if scene.obstacle_pose.shape[0] == 0:
        return u0, jnp.zeros((), u0.dtype)
    c = scene.target_pose[:2]
    to_goal = scene.goal - c
    L = safe_norm(to_goal)
    n0 = perp(u0)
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
    reachable = smoothstep((goal_gap - touch) / jnp.maximum(R - touch, 1e-6))
    w = (jnp.abs(alpha) < beta) * smoothstep(4.0 * (R - gap) / R) * reachable  # (M,)
    psi_l = jnp.max(w * (alpha + beta))  # >= 0: blocked discs have |alpha| < beta
    psi_r = jnp.min(w * (alpha - beta))  # <= 0
    left = psi_l + psi_r < side * (psi_l - psi_r)
    psi = gain * jnp.where(left, psi_l, psi_r)
    if clip:
        psi = jnp.clip(psi, -DETOUR_MAX, DETOUR_MAX)
    return jnp.cos(psi) * u0 + jnp.sin(psi) * n0, psi


def push_direction(
    scene: SceneState, sweep: jax.Array, margin: jax.Array, gain: jax.Array, side: jax.Array
) -> jax.Array:
    """Push direction ``u`` (2,): toward the goal, or round the obstacles blocking the way.

    Each obstacle ``i`` is a disc of radius ``R_i = sweep + rho_i + margin`` in the space of
    the target centre (``rho_i`` its bounding radius, ``sweep`` the half-width swept by the
    target: :func:`~rmpc_jax.rmp.rmp_accel` passes its support distance across the goal
    direction). It blocks the straight push when the segment from the target centre ``c`` to
    the goal enters the disc; seen from ``c`` at bearing ``alpha_i`` from the goal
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
    direction of a robot that turns; :func:`~rmpc_jax.rmp.rmp_accel` snaps it for the flat
    pusher.)

    Args:
      scene: target, obstacles (M, 3) and goal (M may be 0).
      sweep: () half-width swept by the pushed target (m).
      margin: () clearance added to each disc (m).
      gain: () fraction of the tangent detour.
      side: () side bias in [-1, 1].

    Returns:
      (2,) unit vector; :func:`push_frame` when nothing blocks (or M = 0).
    """
    return detour(scene, sweep, margin, gain, side)[0]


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
    e1, e2 = frame_axes(yaw)
    a = jnp.arctan2(jnp.dot(u, e2), jnp.dot(u, e1))  # angle in the box frame
    quarter = 0.5 * jnp.pi
    q = jnp.round(a / quarter) * quarter  # nearest face normal
    if facing is not None:
        f = jnp.arctan2(jnp.dot(facing, e2), jnp.dot(facing, e1))
        qf = jnp.round(f / quarter) * quarter  # the face looking at the object
        keep = jnp.abs(wrap(a - qf)) < quarter / 2 + FACE_HYSTERESIS
        q = jnp.where(keep, qf, q)
        t = q + jnp.clip(wrap(a - q), -limit, limit)
        if turn is not None:
            sense = jnp.where(turn >= 0.0, 1.0, -1.0)
            d = sense * wrap(a - qf)  # turn still needed beyond the facing face's normal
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


def push_gates(rel: jax.Array, u: jax.Array, clearance: jax.Array, reach: jax.Array, slack):
    """Gates of the pushing state, for the robot at ``rel`` (2,) from the push centre.

    "Behind the target" is measured from the push axis, not as an angle at the target
    centre: the robot's offset across ``u`` is compared with ``reach`` (the distance from
    the push centre to the pre-push point), so a long robot beside a corner of the target
    is not taken for one lined up behind it. For two discs this is the angular cone. A
    robot wider than the target (across ``u``) may sit off the axis by the difference,
    ``slack``: its face still covers the target's.

    Args:
      rel: (2,) robot position less the push centre (m).
      u: (2,) unit push direction.
      clearance: () footprint-to-footprint distance robot to target (m).
      reach: () distance from the push centre to the pre-push point (m).
      slack: () how far a bumper wider than the target may sit off the push axis (m, >= 0).

    Returns:
      g_cone () (1 within ``slack + reach sin 20deg`` of the push axis and at least
      ``reach / 2`` behind the push centre, 0 beyond ``slack + reach sin 35deg`` or in front
      of it),
      g_push () = g_cone * g_contact (contact: clearance below 2 cm, off above 6 cm),
      cos_behind () cosine of the angle between robot - target and -u.
    """
    rho = safe_norm(rel)
    along = -jnp.dot(rel, u)
    cos_behind = along / jnp.maximum(rho, 1e-6)
    across = jnp.abs(jnp.dot(rel, perp(u))) - slack
    g_lat = smoothstep((reach * SIN_CONE_OUT - across) / (reach * (SIN_CONE_OUT - SIN_CONE_IN)))
    g_cone = g_lat * smoothstep(along / (0.5 * reach))
    g_contact = 1.0 - smoothstep((clearance - CONTACT_NEAR) / (CONTACT_FAR - CONTACT_NEAR))
    return g_cone, g_cone * g_contact, cos_behind


class PushGeometry(NamedTuple):
    """The push of one robot toward one scene's goal, in the world frame.

    Attributes:
      u: (2,) unit push direction (:func:`detour`, snapped for a robot with ``faces``).
      u_perp: (2,) ``u`` turned by +90 deg.
      psi: () detour turn of ``u`` from the goal direction (rad, + to the left).
      c_v: (2,) push centre: the target centre, shifted along the bumper during a detour.
      rel: (2,) robot position less ``c_v``.
      local: (2,) ``rel`` in the frame ``(u, u_perp)``.
      slack: () spare width of the bumper across ``u``, beyond the target's (m, >= 0).
      reach_r: () the robot's reach along ``u`` from its centre (:func:`ray_distance`).
      reach: () distance from ``c_v`` to the pre-push point along ``-u``.
      p_pre: (2,) pre-push point, where the two footprints' boundaries meet on the push axis.
    """

    u: jax.Array
    u_perp: jax.Array
    psi: jax.Array
    c_v: jax.Array
    rel: jax.Array
    local: jax.Array
    slack: jax.Array
    reach_r: jax.Array
    reach: jax.Array
    p_pre: jax.Array


def push_geometry(robot: RobotState, scene: SceneState, pose_r, shape_r, w) -> PushGeometry:
    """Push direction, push centre and pre-push point of ``robot`` (footprint ``pose_r, shape_r``).

    Args:
      robot: the robot (its ``pos`` and static ``faces``).
      scene: target, obstacles and goal.
      pose_r: (3,) the robot's footprint pose (:func:`~rmpc_jax.rmp.robot_footprint`).
      shape_r: (3,) its ``(hx, hy, r)``.
      w: unpacked weights (``detour_*``, ``push_max``, ``push_offset``).

    Returns:
      The :class:`PushGeometry`.
    """
    c = scene.target_pose[:2]
    # Half-width the target sweeps as it is pushed toward the goal: its support across u0.
    u0 = push_frame(scene)
    sweep = support_distance(perp(u0), scene.target_shape, scene.target_pose[2])
    # Push direction: toward the goal, or along a tangent round the obstacles in the way.
    u, psi = detour(
        scene, sweep, w["detour_margin"], w["detour_gain"], w["detour_side"],
        clip=not robot.faces, u0=u0,
    )  # fmt: skip
    if robot.faces:  # a push direction the faces can make
        u = snap_direction(u, pose_r[2], w["push_max"], facing=c - robot.pos, turn=psi)
    u_perp = perp(u)
    # During a detour the flat bumper, wider than the target's back face, pushes off-centre,
    # shifted away from the obstacles (toward the turn) by a fraction of its spare width, so
    # that it does not sweep wider than the target on the obstacles' side. The push geometry
    # (p_pre, cone, field, orbit) is built round the shifted centre c_v.
    spare = support_distance(u_perp, shape_r, pose_r[2]) - support_distance(
        u_perp, scene.target_shape, scene.target_pose[2]
    )
    slack = jnp.maximum(spare, 0.0)
    toward = jnp.clip(psi / OFFSET_RAMP, -1.0, 1.0)
    # The shift runs along the robot's lateral axis e_r (its bumper face), not across u: the
    # bumper then slides along the face it pushes and stays in contact at p_pre.
    e_r = frame_axes(pose_r[2])[1]
    c_v = c + (w["push_offset"] * slack * toward * jnp.dot(e_r, u_perp)) * e_r
    rel = robot.pos - c_v
    local = jnp.stack([jnp.dot(rel, u), jnp.dot(rel, u_perp)])
    # p_pre is where the two footprints' boundaries meet on the push axis (ray distances of
    # the target along -u and of the robot along u): at or inside contact, for any yaws.
    reach_r = ray_distance(u, shape_r, pose_r[2])
    reach = ray_distance(-u, scene.target_shape, scene.target_pose[2]) + reach_r
    p_pre = c_v - u * reach
    return PushGeometry(u, u_perp, psi, c_v, rel, local, slack, reach_r, reach, p_pre)
