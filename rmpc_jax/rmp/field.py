"""The pushing RMPflow field :func:`rmp_accel`, composed of the leaves below.

Target frame: origin at the push centre ``c_v`` (the target centre, shifted along the bumper
during a detour), x axis along the push direction ``u`` (:func:`~rmpc_jax.rmp.push_geometry`);
``h = m / 2`` with ``m`` the mean footprint size of the target. The leaves:

* ``approach``: goal attractor on the robot toward the pre-push point
  ``p_pre = c - u (ray_target(-u) + ray_robot(u))`` behind the target, where the two
  footprints' boundaries meet on the push axis (at or inside contact); off while pushing. In
  front of the target its metric keeps only the push-axis component: the sideways pull toward
  a point hidden behind a flat face would otherwise be a trap. For a car-like robot with the
  pose approach (``RobotState.turn_radius``) this leaf is :func:`~rmpc_jax.rmp.car_approach`
  instead: a Reeds–Shepp path to the pre-push *pose*, and "lined up" (the push cone) also
  needs the heading within 15–25 deg of ``u`` (``g_line``).
* ``goal``: goal attractor on the target (carried: Jacobian = I), on while pushing; its goal
  is turned with ``u`` (same distance, along ``u``).
* ``field``: the paper's pushing field ``(a1 x^2 - a2 y^2 - a3 h^2, a4 x y)``
  (:func:`~rmpc_jax.rmp.push_field`, evaluated at the disc of the robot's bounding radius
  behind its leading edge on the push axis) as a desired-velocity leaf
  ``f = k (v_des - qdot)``, soft-normalised to ``field_speed`` and slowed as the target nears
  the goal; its metric fades with the distance to the target.
* ``orbit``: tangential desired velocity around the target, the short way round to the side
  opposite the goal; off in the push cone.
* ``target``: collision avoidance robot vs target, gated off in the push cone.
* ``obstacle``: collision avoidance robot vs each obstacle (``M`` leaves, batched).
* ``carried``: collision avoidance target vs each obstacle, with the target treated as
  rigidly carried by the pusher (on while pushing).
* ``damping``: ``f = -k qdot`` with an isotropic metric; it also keeps the root metric full
  rank, so :func:`~rmpc_jax.rmp.resolve` is an ordinary inverse in practice.

"Pushing" is the gate ``g_push`` of :func:`~rmpc_jax.rmp.push_gates`; with the pose approach a
car must also be lined up as a car, heading included (``g_line``). Units are metres and
seconds: accelerations are O(0.1-3) m/s^2 and desired speeds 0.2-0.3 m/s, and the caller clips
to the robot's limits (:data:`~rmpc_jax.rmp.tuning.MAX_SPEED`, :data:`~rmpc_jax.rmp.tuning.MAX_ACCEL` for the
pusher).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from rmpc_jax.rmp.car import car_plan
from rmpc_jax.rmp.flow import (
    damping_group,
    distance_avoidance,
    goal_attractor,
    leaf_2d,
    leaves_1d,
    obstacle_group,
    soft_normalize,
    solve_metric,
    sum_pullbacks,
)
from rmpc_jax.rmp.geometry import pair_jet, robot_footprint
from rmpc_jax.rmp.push import PushGeometry, push_field, push_gates, push_geometry
from rmpc_jax.rmp.state import RobotState, SceneState
from rmpc_jax.rmp.tuning import (
    ATTRACTOR_SOFTNESS,
    COS_FRONT,
    FIELD_REACH,
    FIELD_SOFTNESS,
    ORBIT_ANGLE,
)
from rmpc_jax.rmp.weights import unpack
from rmpc_jax.vec import perp, safe_norm, smoothstep


def rmp_accel(robot: RobotState, scene: SceneState, weights: jax.Array) -> jax.Array:
    """The pushing RMPflow: acceleration of the pusher for one robot, scene and weight vector.

    Pure and shape-static (jit it; vmap it over K weight vectors and S scenes of the same M).
    See the module docstring for the leaves and :data:`~rmpc_jax.rmp.WEIGHT_NAMES` for the weights.

    Args:
      robot: the pusher (pos (2,), vel (2,), radius (), footprint ``half`` (2,), ``yaw`` ()).
      scene: target, obstacles (M, 3) and goal.
      weights: (W,).

    Returns:
      (2,) acceleration (m/s^2), not clipped; finite for any finite input.
    """
    return rmp_accel_and_gear(robot, scene, weights)[0]


def rmp_accel_and_gear(robot: RobotState, scene: SceneState, weights: jax.Array):
    """:func:`rmp_accel` and, for a car, the gear of its approach plan, from one plan.

    The gear is :func:`~rmpc_jax.rmp.car.car_gear`'s (+1 or -1 while the car is less than
    half lined up, 0 from there), taken from the Reeds–Shepp plan the approach leaf makes.
    A policy that needs both calls this rather than ``rmp_accel`` and ``car_gear``: inside
    the look-ahead's ``lax.scan`` XLA does not merge the second plan, the most expensive part
    of the car's field, into the first (measured 2026-12-25, docs/results/push_plan_dev/bench_k32).

    Returns:
      ``(accel (2,), gear ())``; ``gear`` is None for a robot without ``turn_radius``.
    """
    w = unpack(weights)
    v = robot.vel
    pose_r, shape_r = robot_footprint(robot)
    geo = push_geometry(robot, scene, pose_r, shape_r, w)
    # Footprint-to-footprint clearance (0 in face contact, whatever the footprints' sizes).
    clearance, n_t, dd_t, curv_t = pair_jet(
        pose_r, v, shape_r, scene.target_pose, scene.target_shape
    )
    f_app, M_app, g_cone, g_push, g_place, gear = _approach_leaf(robot, scene, geo, clearance, w)
    f_goal, M_goal = _goal_leaf(robot, scene, geo.u, g_push, w)
    f_field, M_field = _field_leaf(robot, scene, geo, clearance, g_cone, w)
    t_hat, f_orb, m_orb = _orbit_leaf(robot, geo, g_cone, w)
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
        leaf_2d(f_app, M_app),
        leaf_2d(f_goal, M_goal),
        leaf_2d(f_field, M_field),
        leaves_1d(
            jnp.stack([t_hat, n_t]),
            jnp.stack([f_orb, f_tgt]),
            jnp.stack([m_orb, m_tgt]),
            jnp.stack([jnp.zeros_like(curv_t), curv_t]),
        ),
        obstacle_group(
            pose_r, shape_r, v, scene.obstacle_pose, scene.obstacle_shape,
            w["obstacle_margin"], w["obstacle_scale"], w,
        ),  # fmt: skip
        # Target vs obstacles, target carried rigidly: its position moves with the robot's.
        obstacle_group(
            scene.target_pose, scene.target_shape, v, scene.obstacle_pose, scene.obstacle_shape,
            w["carried_margin"], g_push * w["carried_scale"], w,
        ),  # fmt: skip
        damping_group(v, w),
    ]
    return solve_metric(*sum_pullbacks(groups)), gear


def _approach_leaf(robot: RobotState, scene: SceneState, geo: PushGeometry, clearance, w):
    """Approach leaf, robot -> pre-push point (or, for a car, pose), and the push gates.

    Returns:
      ``f (2,), M (2, 2), g_cone (), g_push (), g_place (), gear ()``: for a car ``g_cone``
      and ``g_push`` include ``g_line``; ``g_place`` is the cone without it (behind the
      target, whatever the heading: it gates robot-vs-target avoidance); ``gear`` is the
      car's (:func:`rmp_accel_and_gear`), None for a robot without ``turn_radius``.
    """
    u = geo.u
    g_cone, g_push, cos_behind = push_gates(geo.rel, u, clearance, geo.reach, geo.slack)
    g_place = g_cone
    gear = None
    if robot.turn_radius is None:
        # Off while pushing so it never holds the robot back. In front of the target the
        # straight line to p_pre runs through it, and the attractor's sideways pull toward
        # that line, against a flat face, would be a trap; there its metric keeps only the
        # push-axis component and the orbit leaf picks the way round.
        f_app, M_app = goal_attractor(
            robot.pos - geo.p_pre, robot.vel, w["approach_gain"], w["approach_damping"],
            w["approach_scale"],
        )  # fmt: skip
        g_front = smoothstep(-cos_behind / COS_FRONT)
        M_axis = jnp.dot(u, M_app @ u) * jnp.outer(u, u)
        M_app = (1.0 - g_push) * ((1.0 - g_front) * M_app + g_front * M_axis)
    else:  # a car: the pre-push pose, by Reeds–Shepp paths
        # Its control point arrives lined up, so its reach along u is its half-length.
        # The push gates also need it lined up as a car (heading and offset, g_line); the
        # approach drives it on until contact, then the pushing field alone.
        p_pose = geo.c_v - u * (geo.reach - geo.reach_r + robot.half[0])
        f_app, M_app, g_line, gear = car_plan(robot, scene, p_pose, u, geo.slack, w)
        gear = jnp.where(g_line < 0.5, gear, 0.0)  # as car_gear
        g_cone, g_push = g_line * g_cone, g_line * g_push
        M_app = (1.0 - g_push) * M_app
    return f_app, M_app, g_cone, g_push, g_place, gear


def _goal_leaf(robot: RobotState, scene: SceneState, u, g_push, w):
    """Goal leaf: the carried target -> goal (Jacobian I, target velocity = robot velocity).

    The goal it sees is turned with the push direction ``u`` (same distance, along ``u``).

    Returns:
      ``f (2,), M (2, 2)``.
    """
    to_goal = scene.goal - scene.target_pose[:2]
    f_goal, M_goal = goal_attractor(
        -safe_norm(to_goal) * u, robot.vel, w["goal_gain"], w["approach_damping"], 1.0
    )
    return f_goal, w["goal_scale"] * g_push * M_goal


def _field_leaf(robot: RobotState, scene: SceneState, geo: PushGeometry, clearance, g_cone, w):
    """Pushing-field leaf: a desired velocity, soft-normalised, slower as the target nears the goal.

    Slowing down keeps the push from overshooting. The metric is isotropic, so the task-space
    rotation to the target frame drops out of the pullback.

    Returns:
      ``f (2,), M (2, 2)``.
    """
    hx, hy, hr = scene.target_shape[0], scene.target_shape[1], scene.target_shape[2]
    h = 0.5 * (hx + hy) + hr  # m / 2, half the mean footprint size
    a = jnp.stack([w["field_a1"], w["field_a2"], w["field_a3"], w["field_a4"]])
    # The field sees the robot as the disc of its bounding radius behind its leading edge on
    # the push axis (the robot itself, for a disc): its push at contact does not depend on
    # how thin the pusher is along u.
    rp = robot.radius
    local_f = geo.local + jnp.stack([geo.reach_r - rp, jnp.zeros_like(rp)])
    vf = soft_normalize(push_field(local_f, h, a), FIELD_SOFTNESS)
    to_goal = scene.goal - scene.target_pose[:2]
    slow = safe_norm(soft_normalize(to_goal, ATTRACTOR_SOFTNESS))
    v_des = w["field_speed"] * slow * (vf[0] * geo.u + vf[1] * geo.u_perp)
    eye = jnp.eye(2, dtype=robot.pos.dtype)
    f_field = w["track_gain"] * (v_des - robot.vel)
    locality = 1.0 / (1.0 + (jnp.maximum(clearance, 0.0) / FIELD_REACH) ** 2)
    M_field = w["field_scale"] * locality * eye
    if robot.turn_radius is not None:  # a car follows its path until lined up behind
        M_field = g_cone * M_field
    return f_field, M_field


def _orbit_leaf(robot: RobotState, geo: PushGeometry, g_cone, w):
    """Orbit leaf: tangential speed toward the push axis behind the target, the short way round.

    ``phi`` is the signed angle from ``-u`` to ``rel``; its jump at the front (``phi = +-pi``)
    is a split line, not a trap: both sides move away from it. The tangent is frozen
    (``Jdot = 0``). Off in the push cone, and for a car, whose path already goes round.

    Returns:
      ``t_hat (2,), f (), m ()``: a 1-D leaf along the unit tangent ``t_hat``.
    """
    phi = jnp.arctan2(-geo.local[1], -geo.local[0])
    t_hat = perp(geo.rel / jnp.maximum(safe_norm(geo.rel), 1e-6))
    v_t = -w["orbit_speed"] * jnp.clip(phi / ORBIT_ANGLE, -1.0, 1.0)
    f_orb = w["track_gain"] * (v_t - jnp.dot(t_hat, robot.vel))
    m_orb = w["orbit_scale"] * (1.0 - g_cone)
    if robot.turn_radius is not None:  # the car's path already goes round the target
        m_orb = jnp.zeros_like(m_orb)
    return t_hat, f_orb, m_orb
