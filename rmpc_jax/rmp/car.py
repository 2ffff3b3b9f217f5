"""The approach of a car-like robot: a Reeds–Shepp path to the pre-push pose.

For a robot with ``RobotState.turn_radius`` (the RC car) the approach leaf of
:func:`~rmpc_jax.rmp.rmp_accel` is :func:`car_approach`: a Reeds–Shepp path
(:mod:`rmpc_jax.reeds_shepp`) to the pre-push *pose*, and "lined up" (the push cone) also
needs the heading within 15–25 deg of ``u`` (``g_line``). :func:`approach_distance` is the
distance to that pose, for reward shaping, and :func:`car_gear` the gear the plan starts in,
for the car's action mapping. The constants ``RS_*`` and ``LINE_*`` live in
:mod:`rmpc_jax.rmp.tuning`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from rmpc_jax import reeds_shepp
from rmpc_jax.rmp.geometry import footprint_sdf, ray_distance, robot_footprint
from rmpc_jax.rmp.push import PushGeometry, push_frame, push_geometry
from rmpc_jax.rmp.state import RobotState, SceneState
from rmpc_jax.rmp.tuning import (
    LINE_ACROSS_IN,
    LINE_ACROSS_OUT,
    LINE_AHEAD,
    LINE_COS_IN,
    LINE_COS_OUT,
    RS_BRAKE,
    RS_COLLISION_COST,
    RS_CREEP,
    RS_FINAL,
    RS_GEAR,
    RS_SAMPLES,
    RS_SKIP,
    RS_SOFT,
    RS_WORDS,
    VIA_REACHED,
)
from rmpc_jax.rmp.weights import unpack
from rmpc_jax.vec import perp, safe_norm, smoothstep


def rear_axle_pose(robot: RobotState) -> tuple[jax.Array, jax.Array]:
    """A car's heading ``h`` (2,) and rear-axle pose ``(x, y, yaw)`` (3,), ``robot.axle`` behind."""
    h = jnp.stack([jnp.cos(robot.yaw), jnp.sin(robot.yaw)])
    return h, jnp.concatenate([robot.pos - robot.axle * h, robot.yaw[None]])


def car_approach(robot: RobotState, scene: SceneState, p_pre: jax.Array, u: jax.Array, slack, w):
    """Approach leaf of a car-like robot: :func:`car_plan` without the gear.

    Returns:
      ``(f (2,), M (2, 2), g_line ())``.
    """
    f, M, g_line, _ = car_plan(robot, scene, p_pre, u, slack, w)
    return f, M, g_line


def car_plan(robot: RobotState, scene: SceneState, p_pre: jax.Array, u: jax.Array, slack, w):
    """Approach leaf of a car-like robot: drive a Reeds–Shepp path to the pre-push pose.

    A car cannot move its control point sideways (its reachable point velocities are a
    narrow cone round the heading), so a point attractor toward ``p_pre`` either turns it
    the wrong way or leaves it crawling on full lock. What the push needs is the pre-push
    *pose*: the control point at ``p_pre`` with the heading along ``u``. Among the
    ``RS_WORDS`` shortest of the 44 Reeds–Shepp words from the rear axle's pose to that pose
    (:mod:`rmpc_jax.reeds_shepp`, turning radius ``robot.turn_radius``; the collision check
    below is nearly all of the car's field, and a longer word is almost never the cheapest:
    the 12 shortest choose as all 44 in 99.98 % of development states, docs/benchmarks.md),
    the leaf takes the shortest after charging each ``RS_COLLISION_COST`` metres per metre of
    its length along which the car's footprint (three discs of its half-width along the
    heading) overlaps an obstacle (``obstacle_margin`` added) or the target (except over its
    last ``RS_FINAL``, which may end in contact) — each sampled pose counting from 0 to 1 as
    the overlap deepens over ``RS_SOFT``, so that the charge changes smoothly as the car
    drives, and a collision that every word shares (a pre-push pose within the margin of an
    obstacle) costs every word the same instead of favouring longer ones —, and a word that
    starts in the gear opposite
    to the car's motion twice its stopping distance ``v^2 / (2 RS_BRAKE)`` plus ``RS_GEAR``,
    which also settles near-ties between words of opposite first gears. First segments
    shorter than ``RS_SKIP`` count as driven. Re-planned at every call, the first segment is a
    feedback law (the shortest-path synthesis of Souères & Laumond 1996): its gear and
    curvature ``kappa`` give the desired control-point velocity
    ``w_des = s gear (h + b kappa n)`` (``h, n`` heading and its normal, ``b`` = ``robot.axle``),
    at the approach speed ``approach_gain / approach_damping`` braked at ``RS_BRAKE`` into
    the next cusp or the pose. The leaf tracks it, ``f = approach_damping (w_des - v)``,
    with the isotropic metric ``approach_scale I``; the robot's mapping turns the resolved
    acceleration into speed and steering.

    The car is *lined up* (``g_line``) when its rear axle is behind the pose's (fading out
    over ``LINE_AHEAD`` past it), within ``slack + LINE_ACROSS_IN`` of the push axis (off
    beyond ``slack + LINE_ACROSS_OUT``) and with its heading within ``LINE_COS_IN`` of ``u``
    (off beyond ``LINE_COS_OUT``), times the weight ``line_gate`` (1 by default; 0 keeps the
    car from counting as lined up); from there a forward push with the flat bumper works. The
    pushing field cannot steer a car onto the line, so the push gates of
    :func:`~rmpc_jax.rmp.rmp_accel` take ``g_line``. Until it is lined up the path aims
    ``stage_distance (1 - g_line)`` behind the pose (a weight), so that it ends in a straight
    run clear of the target's corners; the re-plan of an exact pose is poorly conditioned
    near it (short words of opposite gears), and the staged pose keeps the car from
    shuffling at contact. A scene with a via pose on (``scene.via``, :mod:`rmpc_jax.rmp.via`)
    takes the via as the path's goal instead, until the rear axle is within ``VIA_REACHED``
    of it or the car is lined up.

    Args:
      robot: with ``yaw``, ``half``, ``turn_radius`` and ``axle``.
      scene: target and obstacles (for the collision charge).
      p_pre: (2,) pre-push point of the control point, in contact.
      u: (2,) unit push direction (the pose's heading).
      slack: () how far a bumper wider than the target may sit off the push axis (m).
      w: unpacked weights.

    Returns:
      ``(f (2,), M (2, 2), g_line (), gear ())``: the leaf, how lined up the car is, and the
      gear of the chosen word's first segment (+1 forward, -1 reverse).
    """
    radius, b = robot.turn_radius, robot.axle
    h, start = rear_axle_pose(robot)
    heading = jnp.arctan2(u[1], u[0])[None]
    g_line = line_up(robot, p_pre, u, slack, w)
    # Until then it aims stage_distance further back, so that its path ends in a straight run.
    goal = jnp.concatenate([p_pre - (b + w["stage_distance"] * (1.0 - g_line)) * u, heading])
    if scene.via is not None:  # a reposition leg first (rmpc_jax.rmp.via), until within reach of it
        to_via = ((scene.via[3] > 0.5) & (g_line < 0.5)
                  & (safe_norm(start[:2] - scene.via[:2]) > VIA_REACHED))  # fmt: skip
        goal = jnp.where(to_via, scene.via[:3], goal)
    safe, cost = charged_words(robot, scene, start, goal, w["obstacle_margin"])
    # A word that starts in the other gear first has to stop: the car runs on for
    # v^2 / (2 a) while braking and comes back, so charge twice that. With the car's own
    # momentum this also breaks the near-ties between words of opposite first gears.
    v_along = jnp.dot(robot.vel, h)
    gears, kinds, runs = jax.vmap(lambda p: reeds_shepp.first_move(p, RS_SKIP))(safe)  # (C,)
    against = gears * v_along < -0.01  # m/s
    cost = cost + jnp.where(against, v_along**2 / RS_BRAKE + RS_GEAR, 0.0)
    i = jnp.argmin(cost)
    gear, kind, run = gears[i], kinds[i], runs[i]
    speed = jnp.minimum(
        w["approach_gain"] / w["approach_damping"],
        jnp.maximum(jnp.sqrt(2.0 * RS_BRAKE * run), RS_CREEP),
    )
    w_des = gear * speed * (h + (b * kind / radius) * perp(h))
    f = w["approach_damping"] * (w_des - robot.vel)
    return f, w["approach_scale"] * jnp.eye(2, dtype=f.dtype), g_line, gear


def line_up(robot: RobotState, p_pre: jax.Array, u: jax.Array, slack, w) -> jax.Array:
    """How lined up the car is behind the pose ``p_pre, u`` (``g_line`` of :func:`car_plan`), ()."""
    b = robot.axle
    h, start = rear_axle_pose(robot)
    contact = p_pre - b * u
    rel = start[:2] - contact
    across = jnp.abs(rel[0] * u[1] - rel[1] * u[0]) - slack
    cos_head = jnp.dot(h, u)
    return w["line_gate"] * (
        smoothstep((LINE_ACROSS_OUT - across) / (LINE_ACROSS_OUT - LINE_ACROSS_IN))
        * smoothstep((cos_head - LINE_COS_OUT) / (LINE_COS_IN - LINE_COS_OUT))
        * smoothstep((LINE_AHEAD - jnp.dot(rel, u)) / LINE_AHEAD)
    )  # scaled by the weight line_gate (1: as measured; 0: never lined up, RMPC's escape)


def charged_words(robot: RobotState, scene: SceneState, start: jax.Array, goal: jax.Array,
                  obstacle_margin) -> tuple[reeds_shepp.Path, jax.Array]:  # fmt: skip
    """The ``RS_WORDS`` shortest Reeds–Shepp words and their lengths charged for collisions.

    From ``start`` to ``goal``, rear-axle poses (3,); the charge is :func:`collided_length`.

    Returns:
      ``(words, cost)``: (C,) words, with 0 lengths where a word does not exist, and (C,)
      their costs in metres, ``inf`` where it does not.
    """
    words = reeds_shepp.candidates(start, goal, robot.turn_radius)  # (44,) words
    if RS_WORDS < words.length.shape[0]:  # only the RS_WORDS shortest are checked and chosen from
        keep = jax.lax.top_k(-words.length, RS_WORDS)[1]
        words = jax.tree.map(lambda x: x[keep], words)  # (C,) words
    finite = jnp.isfinite(words.length)
    safe = reeds_shepp.Path(words.kinds, jnp.where(finite[:, None], words.lengths, 0.0),
                            jnp.where(finite, words.length, 0.0))  # fmt: skip
    cost = words.length + RS_COLLISION_COST * collided_length(
        robot, scene, start, safe, obstacle_margin
    )
    return safe, jnp.where(finite, cost, jnp.inf)


def collided_length(robot: RobotState, scene: SceneState, start: jax.Array, words: reeds_shepp.Path,
                    obstacle_margin) -> jax.Array:  # fmt: skip
    """How many metres of each word the car drives in collision, (C,) for C words.

    ``RS_SAMPLES`` rear-axle poses along each word from ``start`` (3,); at each, the car's
    footprint is three discs of its half-width along the heading, and the pose counts from 0
    (the discs clear every obstacle by ``obstacle_margin`` and the target by nothing) to 1
    (``RS_SOFT`` deeper), the target not at all over the word's last ``RS_FINAL`` (the path
    may end in contact). The mean over the poses times the word's length: a stretch in
    collision costs the same in a short word as in a long one, and the charge changes
    smoothly as the car drives.
    """
    radius, b = robot.turn_radius, robot.axle
    poses = jax.vmap(reeds_shepp.sample_poses, (None, 0, None, None))(
        start, words, radius, RS_SAMPLES
    )  # (C, S, 3) rear-axle poses
    half_len, half_w = robot.half[0], robot.half[1]
    heading = jnp.stack([jnp.cos(poses[..., 2]), jnp.sin(poses[..., 2])], -1)  # (C, S, 2)
    offsets = jnp.stack([b - (half_len - half_w), b, b + (half_len - half_w)])  # (3,)
    discs = (
        poses[..., None, :2] + offsets[None, None, :, None] * heading[..., None, :]
    )  # (C, S, 3, 2)
    obj_pose = jnp.concatenate([scene.target_pose[None], scene.obstacle_pose])  # (N, 3)
    obj_shape = jnp.concatenate([scene.target_shape[None], scene.obstacle_shape])
    sdf = jax.vmap(footprint_sdf, (None, 0, 0), -1)
    dist = jax.vmap(jax.vmap(jax.vmap(sdf, (0, None, None)), (0, None, None)), (0, None, None))(
        discs, obj_pose, obj_shape
    )  # (C, S, 3, N)
    dist = jnp.min(dist, axis=2)  # (C, S, N)
    frac = (jnp.arange(RS_SAMPLES) + 0.5) / RS_SAMPLES
    final = frac[None, :] * words.length[:, None] > words.length[:, None] - RS_FINAL  # (C, S)
    margin = jnp.concatenate([jnp.zeros(1), jnp.full(obj_pose.shape[0] - 1, obstacle_margin)])
    overlap = jnp.clip((half_w + margin[None, None, :] - dist) / RS_SOFT, 0.0, 1.0)  # (C, S, N)
    overlap = overlap.at[:, :, 0].set(jnp.where(final, 0.0, overlap[:, :, 0]))
    return words.length * jnp.mean(jnp.max(overlap, -1), -1)


def pose_point(robot: RobotState, geo: PushGeometry) -> jax.Array:
    """The control point of a car lined up behind the target, in contact (2,).

    Lined up its reach along ``u`` is its half-length, so the pre-push point ``geo.p_pre``
    (for the robot at its current yaw) moves to ``c_v - u (reach_target + half_length)``.
    """
    return geo.c_v - geo.u * (geo.reach - geo.reach_r + robot.half[0])


def car_gear(robot: RobotState, scene: SceneState, weights: jax.Array) -> jax.Array:
    """The gear in which the car's approach plan starts, for its action mapping.

    The plan of the approach leaf of :func:`~rmpc_jax.rmp.rmp_accel` (:func:`car_plan`, with
    the field's push geometry and the same inputs; a policy that also needs the field takes
    both from :func:`~rmpc_jax.rmp.rmp_accel_and_gear`, which plans once, since XLA does not
    always merge the two plans):
    +1 forward or -1 reverse while the car is less than half lined up (``g_line < 0.5``),
    and 0 from there, where the push takes over and the mapping chooses the gear itself
    (:meth:`rmpc_jax.robots.RcCar.point_to_command`). The resolved acceleration mixes the
    approach with the other leaves, so its direction alone may ask a car that has to back
    up for a sideways move, which the mapping would make forward at full lock.

    Args:
      robot: with ``yaw``, ``half``, ``turn_radius`` and ``axle``.
      scene: target, obstacles and goal.
      weights: (W,), as given to ``rmp_accel``.

    Returns:
      () +1, -1 or 0 (float).
    """
    w = unpack(weights)
    pose_r, shape_r = robot_footprint(robot)
    geo = push_geometry(robot, scene, pose_r, shape_r, w)
    _, _, g_line, gear = car_plan(robot, scene, pose_point(robot, geo), geo.u, geo.slack, w)
    return jnp.where(g_line < 0.5, gear, 0.0)


def approach_distance(robot: RobotState, scene: SceneState) -> jax.Array:
    """How far the robot is from pushing straight toward the goal (m), for reward shaping.

    The distance from the robot to the pre-push pose of the straight push (push direction
    :func:`push_frame`, no detour, no weights): for a robot that turns
    (``robot.turn_radius``) the length of the shortest Reeds–Shepp path from its rear axle
    to the pose lined up behind the target (:mod:`rmpc_jax.reeds_shepp`), otherwise the
    Euclidean distance of its control point to the pre-push point. It ignores obstacles;
    RMPC uses ``-shaping * approach_distance`` as a potential (``planners.rmpc_base``).

    Returns:
      () distance, finite for any finite input.
    """
    u = push_frame(scene)
    pose_r, shape_r = robot_footprint(robot)
    behind = ray_distance(-u, scene.target_shape, scene.target_pose[2])
    if robot.turn_radius is None:
        p_pre = scene.target_pose[:2] - u * (behind + ray_distance(u, shape_r, pose_r[2]))
        return safe_norm(robot.pos - p_pre)
    _, start = rear_axle_pose(robot)
    rear = scene.target_pose[:2] - u * (behind + robot.half[0] + robot.axle)
    goal = jnp.concatenate([rear, jnp.arctan2(u[1], u[0])[None]])
    return reeds_shepp.shortest_path(start, goal, robot.turn_radius).length
