"""The ``"pusher"`` kind: the paper's holonomic planar pusher, ``u = (vx, vy, ax, ay)``."""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import jax.numpy as jnp
import numpy as np

from rmpc_jax.robots.base import CONTACT_HALF_HEIGHT, CONTACT_Z
from rmpc_jax.vec import clip_norm


@dataclasses.dataclass(frozen=True)
class PusherParams:
    """The holonomic planar pusher: a flat box bumper on slide x/y joints.

    Attributes:
      depth: bumper size along the robot's x axis (m).
      width: bumper size along the robot's y axis (m).
      height: bumper height (m); it collides within the shared contact slab.
      mass: moving mass (kg).
      max_speed: commanded speed limit (m/s), a norm bound on ``(vx, vy)``.
      max_accel: acceleration limit (m/s^2), a norm bound on ``(ax, ay)``.
      kv: velocity-actuator gain (N s/m); with ``mass`` it sets a 0.02 s time constant.
      max_force: actuator force limit per axis (N).
      friction: bumper-object sliding friction.
    """

    depth: float = 0.06
    width: float = 0.20
    height: float = 0.04
    mass: float = 2.0
    max_speed: float = 0.3
    max_accel: float = 2.0
    kv: float = 100.0
    max_force: float = 60.0
    friction: float = 0.5


class Pusher:
    """The ``"pusher"`` kind. Joint state: ``qpos = (x, y)``, yaw fixed by the scene."""

    name: ClassVar[str] = "pusher"
    Params: ClassVar[type] = PusherParams
    nq: ClassVar[int] = 2
    nu: ClassVar[int] = 2
    FIXED_FACES: ClassVar[bool] = True  # pushes through the faces of a box that never turns
    BUDGET_FLOOR: ClassVar[int] = 80  # the study's fixed T (docs/results.md, "The episode budget T")

    @staticmethod
    def half_extents(p: PusherParams) -> tuple[float, float]:
        """Footprint half extents of the bumper in the robot frame."""
        return (p.depth / 2, p.width / 2)

    @staticmethod
    def radius(p: PusherParams) -> float:
        """Bounding radius of the bumper footprint."""
        return float(np.hypot(p.depth / 2, p.width / 2))

    @staticmethod
    def mjcf_body(p: PusherParams, x: float, y: float, yaw: float) -> str:
        """MJCF for the robot body. Slide joints use ``ref`` so that qpos is the world position."""
        hx, hy = Pusher.half_extents(p)
        i_xx = p.mass * (p.width**2 + p.height**2) / 12
        i_yy = p.mass * (p.depth**2 + p.height**2) / 12
        i_zz = p.mass * (p.depth**2 + p.width**2) / 12
        return (
            f'<body name="robot" pos="{x:.9g} {y:.9g} {CONTACT_Z}">\n'
            f'  <joint name="robot_x" type="slide" axis="1 0 0" ref="{x:.9g}"/>\n'
            f'  <joint name="robot_y" type="slide" axis="0 1 0" ref="{y:.9g}"/>\n'
            f'  <inertial pos="0 0 0" mass="{p.mass}" diaginertia="{i_xx:.6g} {i_yy:.6g} {i_zz:.6g}"/>\n'
            f'  <geom name="robot_bumper" type="box" size="{hx} {hy} {CONTACT_HALF_HEIGHT}" '
            f'euler="0 0 {yaw:.9g}" contype="0" conaffinity="0" rgba="0.2 0.3 0.9 1"/>\n'
            "</body>\n"
        )

    @staticmethod
    def collision_geoms() -> tuple[str, ...]:
        """Names of the robot geoms that get a contact pair with every object."""
        return ("robot_bumper",)

    @staticmethod
    def mjcf_actuators(p: PusherParams) -> str:
        """Velocity actuators on the two slide joints."""
        common = (
            f'kv="{p.kv}" ctrlrange="{-p.max_speed} {p.max_speed}" '
            f'forcerange="{-p.max_force} {p.max_force}"'
        )
        return (
            f'<velocity name="robot_vx" joint="robot_x" {common}/>\n'
            f'<velocity name="robot_vy" joint="robot_y" {common}/>\n'
        )

    @staticmethod
    def control_point(qpos_r: jnp.ndarray, qvel_r: jnp.ndarray):
        """The RMP control point: ``(pos (2,), vel (2,))`` from joint state ``(2,), (2,)``."""
        return qpos_r[:2], qvel_r[:2]

    @staticmethod
    def turning(p: PusherParams) -> None:
        """None: the pusher moves in any direction (no turning radius)."""
        return None

    @staticmethod
    def approach_speed(p: PusherParams) -> None:
        """None: RMPflow's weights are the pusher's own (no rescaling)."""
        return None

    @staticmethod
    def heading(qpos_r: jnp.ndarray, scene_yaw: jnp.ndarray) -> jnp.ndarray:
        """Current yaw of the footprint (): fixed at the scene's yaw for the pusher."""
        return scene_yaw

    @staticmethod
    def accel_to_action(p: PusherParams, qvel_r, accel, dt: float, qpos_r=None,
                        gear=None) -> jnp.ndarray:
        """Clip an acceleration (2,) to the limits and integrate it: ``u = (vx, vy, ax, ay)``.

        ``qpos_r`` and ``gear`` are accepted for a uniform interface (the car needs them) and
        unused.
        """
        a = clip_norm(accel, p.max_accel)
        v = clip_norm(qvel_r[:2] + a * dt, p.max_speed)
        return jnp.concatenate([v, a])

    @staticmethod
    def command_to_action(p: PusherParams, qpos_r, qvel_r, cmd, dt: float) -> jnp.ndarray:
        """Track a native command (desired velocity (2,)) within the acceleration limit."""
        a = clip_norm((cmd - qvel_r[:2]) / dt, p.max_accel)
        return jnp.concatenate([clip_norm(qvel_r[:2] + a * dt, p.max_speed), a])

    @staticmethod
    def command_scale(p: PusherParams) -> jnp.ndarray:
        """Typical magnitude of each native command component, for sampling noise (2,)."""
        return jnp.array([p.max_speed, p.max_speed])

    @staticmethod
    def clip_command(p: PusherParams, cmd: jnp.ndarray) -> jnp.ndarray:
        """Project native commands (..., 2) onto the limits."""
        n = jnp.sqrt(jnp.sum(cmd * cmd, axis=-1, keepdims=True) + 1e-12)
        return cmd * jnp.minimum(1.0, p.max_speed / n)

    @staticmethod
    def clip_action(p: PusherParams, u: jnp.ndarray) -> jnp.ndarray:
        """Project an action (4,) onto the speed and acceleration limits."""
        return jnp.concatenate([clip_norm(u[:2], p.max_speed), clip_norm(u[2:], p.max_accel)])

    @staticmethod
    def within_limits(p: PusherParams, u, rtol: float = 1e-5) -> jnp.ndarray:
        """Whether an action (4,) respects the speed and acceleration limits (bool ())."""
        u = jnp.asarray(u)
        return (jnp.linalg.norm(u[:2]) <= p.max_speed * (1 + rtol)) & (
            jnp.linalg.norm(u[2:]) <= p.max_accel * (1 + rtol)
        )

    @staticmethod
    def action_to_ctrl(p: PusherParams, u: jnp.ndarray) -> jnp.ndarray:
        """Actuator controls (2,): the commanded velocity."""
        return u[:2]
