"""What a robot kind is: the :class:`RobotKind` protocol and the shared contact slab.

A kind is a class of static methods over a frozen, hashable parameter dataclass (so that
the parameters can be a static jit argument); the scene compiler (host side) and the
planners (pure JAX) use only the members listed in :class:`RobotKind`.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import jax

# Height of the horizontal slab in which every planar collision geom lives, so that all
# contact normals are horizontal (objects and robot sit on planar joints).
CONTACT_Z = 0.03
CONTACT_HALF_HEIGHT = 0.02


@runtime_checkable
class RobotKind(Protocol):
    """A robot kind, e.g. :class:`~rmpc_jax.robots.Pusher` (the class itself, not an instance).

    ``p`` is the kind's ``Params`` instance; ``qpos_r``, ``qvel_r`` are the robot's joint
    state (nq,); ``u`` is an action (4,). An all-zero action stops every kind.

    Attributes:
      name: the scene's ``robot.kind``.
      Params: the frozen parameter dataclass.
      nq: robot joints.
      nu: robot actuators.
      FIXED_FACES: the footprint never turns, so RMPflow snaps pushes onto its faces.
      BUDGET_FLOOR: the least episode budget of ``--steps auto`` (control steps), read off
        the kind's success-vs-T curve on development scenes (:mod:`rmpc_jax.study.budget`).
    """

    name: str
    Params: type
    nq: int
    nu: int
    FIXED_FACES: bool
    BUDGET_FLOOR: int

    # Host side: geometry and MJCF.
    @staticmethod
    def half_extents(p: Any) -> tuple[float, float]:
        """Footprint half extents in the robot frame (m)."""

    @staticmethod
    def radius(p: Any) -> float:
        """Bounding radius of the footprint (m)."""

    @staticmethod
    def mjcf_body(p: Any, x: float, y: float, yaw: float) -> str:
        """MJCF of the robot body at the initial pose; qpos is the world pose."""

    @staticmethod
    def collision_geoms() -> tuple[str, ...]:
        """Names of the robot geoms that get a contact pair with every object."""

    @staticmethod
    def mjcf_actuators(p: Any) -> str:
        """MJCF of the robot's actuators."""

    @staticmethod
    def turning(p: Any) -> tuple[float, float] | None:
        """``(turn_radius, axle)`` of a robot that turns, or None for a holonomic one."""

    @staticmethod
    def approach_speed(p: Any) -> float | None:
        """Cruise speed (m/s) of RMPflow's approach with the default weights, or None.

        None keeps the weights' own speed (0.25 m/s);
        :func:`rmpc_jax.planners.base.field_weights` applies it.
        """

    # Pure JAX: state, actions and controls.
    @staticmethod
    def control_point(qpos_r: jax.Array, qvel_r: jax.Array) -> tuple[jax.Array, jax.Array]:
        """RMPflow's control point ``(pos (2,), vel (2,))``: the footprint centre."""

    @staticmethod
    def heading(qpos_r: jax.Array, scene_yaw: jax.Array) -> jax.Array:
        """Current yaw of the footprint ()."""

    @staticmethod
    def accel_to_action(p: Any, qvel_r, accel, dt: float, qpos_r=None, gear=None) -> jax.Array:
        """The action (4,) that realises an acceleration (2,) of the control point within the limits.

        ``gear`` (): for a robot that turns, the gear of the approach plan (+1, -1, or 0/None:
        the robot's own choice); holonomic robots ignore it.
        """

    @staticmethod
    def command_to_action(p: Any, qpos_r, qvel_r, cmd, dt: float) -> jax.Array:
        """The action (4,) that tracks a native command (2,) within the limits (MPC)."""

    @staticmethod
    def command_scale(p: Any) -> jax.Array:
        """Typical magnitude of each native command component (2,), for sampling noise."""

    @staticmethod
    def clip_command(p: Any, cmd: jax.Array) -> jax.Array:
        """Native commands (..., 2) projected onto the limits."""

    @staticmethod
    def clip_action(p: Any, u: jax.Array) -> jax.Array:
        """An action (4,) projected onto the limits."""

    @staticmethod
    def within_limits(p: Any, u, rtol: float = 1e-5) -> jax.Array:
        """Whether an action (4,) respects the limits (bool ())."""

    @staticmethod
    def action_to_ctrl(p: Any, u: jax.Array) -> jax.Array:
        """Actuator controls (nu,) of an action (4,)."""
