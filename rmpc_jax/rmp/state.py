"""What the field reads of the world: the robot and the scene, as frozen pytree dataclasses.

A field of :class:`RobotState` or :class:`SceneState` is traced exactly when it is an array;
``RobotState.faces`` is static.
"""

from __future__ import annotations

import dataclasses

import jax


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
        flat pusher): :func:`~rmpc_jax.rmp.rmp_accel` then snaps push directions to within
        ``push_max`` of a face normal (:func:`~rmpc_jax.rmp.snap_direction`) and side-steps
        round obstacles that need a larger turn (:func:`~rmpc_jax.rmp.push_direction`).
      turn_radius: () smallest turning radius (m) of a car-like robot, or None for a robot
        that moves in any direction. With it the approach drives a Reeds–Shepp path to the
        pre-push *pose* (:func:`~rmpc_jax.rmp.car_approach`) instead of attracting the point.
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
      via: (4,) ``x, y, yaw, on`` of a car's via pose (:mod:`rmpc_jax.rmp.via`): with
        ``on`` > 0.5 the approach drives there first, until within ``VIA_REACHED`` of it; or
        None (no via, the approach of a robot without one).
    """

    target_pose: jax.Array
    target_shape: jax.Array
    obstacle_pose: jax.Array
    obstacle_shape: jax.Array
    goal: jax.Array
    via: jax.Array | None = None
