"""The ``"rccar"`` kind: the paper's 1/10-scale RC car, ``u = (v, delta, a, omega)``."""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

import jax.numpy as jnp
import numpy as np

from rmpc_jax.robots.base import CONTACT_HALF_HEIGHT, CONTACT_Z
from rmpc_jax.vec import clip_norm


@dataclasses.dataclass(frozen=True)
class RcCarParams:
    """The paper's 1/10-scale RC car: a kinematic bicycle with a flat front bumper.

    Body frame: origin at the centre of the footprint box (``length`` x ``width``), x forward.
    The rear axle sits ``rear_overhang`` ahead of the rear end, the front axle ``wheelbase``
    ahead of it; the bumper is the front ``bumper_depth`` of the footprint.

    Attributes:
      wheelbase: rear-to-front axle distance L (m).
      length: overall length, bumper included (m).
      width: chassis width (m).
      rear_overhang: rear end to rear axle (m).
      bumper_depth: bumper size along x (m); the bumper is the pushing surface.
      bumper_width: bumper size along y (m).
      max_steer: steering-angle limit |delta| (rad); 0.5 rad gives a 0.48 m turning radius.
      max_speed: longitudinal speed limit |v| (m/s), forward and reverse (the pusher's is
        0.3 m/s).
      approach_speed: cruise speed of RMPflow's approach with the default weights (m/s);
        the field's ``approach_gain`` is scaled by it over the default weights' speed
        (``approach_gain / approach_damping`` = 0.25 m/s, the pusher's), sampled weights
        alike (:func:`rmpc_jax.planners.base.field_weights`). Pushing keeps the field's
        ``field_speed`` (0.25 m/s).
      max_accel: longitudinal acceleration limit |a| (m/s^2); also bounds the norm of the
        control-point acceleration taken from RMPflow.
      reverse_angle: the car reverses only when the desired control-point velocity points
        more than this angle (rad, in (pi/2, pi]) away from the heading; pi: never.
      turn_speed: fraction of the desired control-point speed at which the car drives while
        it turns at full lock toward a desired velocity outside its reach (at most 1).
      mass: moving mass (kg).
      kv: longitudinal velocity-actuator gain at the rear axle (N s/m); 0.02 s with ``mass``.
      kv_lateral: lateral damping of the rear axle (N s/m), the tyres' no-slip constraint.
      kv_yaw: yaw-rate actuator gain (N m s/rad); ~0.01 s with the default inertia.
      max_force: force limit of the longitudinal and lateral actuators (N).
      max_torque: torque limit of the yaw-rate actuator (N m). The default, 12, holds a
        full steering reversal at full speed (``kv_yaw * 2 * max_yaw_rate`` = 10.5 N m)
        unsaturated: C MuJoCo gives a saturated actuator no velocity derivative, so its
        implicit step turns into an explicit one that oscillates at this gain, while MJX
        keeps the derivative (at 5 N m the two parted by 0.6 rad within 1 s of a reversal).
      friction: bumper/chassis-object sliding friction.
    """

    wheelbase: float = 0.26
    length: float = 0.30
    width: float = 0.19
    rear_overhang: float = 0.02
    bumper_depth: float = 0.02
    bumper_width: float = 0.19
    max_steer: float = 0.5
    max_speed: float = 0.5
    approach_speed: float = 0.5
    max_accel: float = 2.0
    reverse_angle: float = 2.6
    turn_speed: float = 0.5
    mass: float = 1.5
    kv: float = 75.0
    kv_lateral: float = 150.0
    kv_yaw: float = 5.0
    max_force: float = 30.0
    max_torque: float = 12.0
    friction: float = 0.5

    def __post_init__(self):
        if self.rear_overhang + self.wheelbase > self.length + 1e-9:
            raise ValueError(
                "scene.robot: rear_overhang + wheelbase must fit within the length "
                f"({self.rear_overhang} + {self.wheelbase} > {self.length})"
            )
        if not self.rear_overhang < self.length / 2:
            raise ValueError(
                "scene.robot.rear_overhang: the rear axle must lie behind the centre, got "
                f"{self.rear_overhang} >= {self.length / 2}"
            )
        if self.bumper_depth >= self.length:
            raise ValueError(
                f"scene.robot.bumper_depth: must be below the length, got {self.bumper_depth}"
            )
        if not self.max_steer < math.pi / 2:
            raise ValueError(f"scene.robot.max_steer: must be below pi/2, got {self.max_steer}")
        if not self.turn_speed <= 1.0:
            raise ValueError(f"scene.robot.turn_speed: must be at most 1, got {self.turn_speed}")
        if not math.pi / 2 < self.reverse_angle <= math.pi:
            raise ValueError(
                f"scene.robot.reverse_angle: must lie in (pi/2, pi], got {self.reverse_angle}"
            )

    @property
    def rear_axle(self) -> float:
        """Body-frame x of the rear axle (m, negative)."""
        return -self.length / 2 + self.rear_overhang

    @property
    def bumper_x(self) -> float:
        """Body-frame x of the bumper centre (m)."""
        return self.length / 2 - self.bumper_depth / 2

    @property
    def reach(self) -> float:
        """Distance b from the rear axle to the control point, the footprint centre (m)."""
        return -self.rear_axle

    @property
    def max_yaw_rate(self) -> float:
        """Largest yaw rate, at full speed and full lock (rad/s)."""
        return self.max_speed * math.tan(self.max_steer) / self.wheelbase


class RcCar:
    """The ``"rccar"`` kind: a car-like robot driven by (velocity, steering) commands.

    **Model.** A planar base (slide x, slide y, hinge yaw) with ``qpos = (x, y, yaw)``, the
    world pose of the footprint centre. The body frame has the identity orientation at
    ``qpos = 0`` and the yaw lives only in ``qpos`` (the scene's yaw goes into the initial
    qpos), so every scene of one template has the same MJX sparsity. Three velocity
    actuators realise the kinematic bicycle (rear axle without side slip)::

        ctrl = (v, 0, v tan(delta) / L)

    ``v`` on a site transmission along the body x axis at the rear axle, ``0`` along its
    body y axis (a stiff lateral damper: the tyres' no-slip constraint) and the yaw rate on
    the hinge. Site transmissions turn with the body, so ``action_to_ctrl(p, u)`` needs no
    state and the nonholonomic constraint holds in every physics substep, not only at each
    control step (world-frame slide targets ``v (cos yaw, sin yaw)`` computed once per
    control step would go stale as the car turns within it). Collision geoms: chassis and
    bumper, boxes in the shared contact slab, each paired with every object.

    **Action** ``u = (v, delta, a, omega)``: rear-axle speed (m/s, signed; negative is
    reverse), steering angle (rad), the longitudinal acceleration that led to ``v``
    (m/s^2) and the resulting yaw rate ``omega = v tan(delta) / L`` (rad/s). The zero action
    stops the car. ``action_to_ctrl`` uses ``(v, delta)`` only, so the physics always obeys
    the bicycle. The native command (MPC) is ``(v, delta)``.

    **Control point and mapping.** The control point is the footprint centre, as for the
    pusher: RMPflow sees the robot as its footprint box at the current yaw
    (:meth:`heading`), centred on the control point, so the bumper's contact geometry is
    the footprint's front face. The centre lies ``b`` (:attr:`RcCarParams.reach`) ahead of
    the rear axle, and a point ahead of the axle of a unicycle is feedback linearisable
    (the point-offset linearisation: Siciliano et al., *Robotics: Modelling, Planning and
    Control*, 2009, Sec. 11.6.2; De Luca, Oriolo & Samson, *Feedback control of a
    nonholonomic car-like robot*, 1998): its velocity in the heading frame is
    ``(v, b omega)``, so ``v = w . h`` and ``omega = (w . n) / b`` realise any desired point
    velocity ``w``. The car adds the steering limit ``|omega| <= |v| tan(delta_max) / L``:
    the reachable point velocities form a double cone of half-angle
    ``beta = atan(b tan(delta_max) / L)`` around the heading. :meth:`accel_to_action` takes
    ``w = pdot + a dt`` from RMPflow's acceleration ``a`` of the point (norm-clipped to
    ``max_accel``) and projects it onto that cone (minimum-norm; forward unless ``w`` points
    more than ``reverse_angle`` behind), with the speed of a projection onto the cone's edge
    floored at ``turn_speed |w|``, so that the car keeps turning toward a ``w`` outside its
    reach instead of stopping; then ``delta = atan(omega L / v)`` and ``v`` is limited by the
    acceleration and speed limits (``delta`` is kept: it fixes the path's curvature).
    """

    name: ClassVar[str] = "rccar"
    Params: ClassVar[type] = RcCarParams
    nq: ClassVar[int] = 3
    nu: ClassVar[int] = 3
    FIXED_FACES: ClassVar[bool] = False  # it turns: push directions are not snapped
    BUDGET_FLOOR: ClassVar[int] = 450  # 54 of 72 development scenes within 450, 46 within 300 (docs/rccar.md)

    @staticmethod
    def half_extents(p: RcCarParams) -> tuple[float, float]:
        """Footprint half extents in the robot frame (the box around chassis and bumper)."""
        return (p.length / 2, max(p.width, p.bumper_width) / 2)

    @staticmethod
    def radius(p: RcCarParams) -> float:
        """Bounding radius of the footprint."""
        return float(np.hypot(*RcCar.half_extents(p)))

    @staticmethod
    def mjcf_body(p: RcCarParams, x: float, y: float, yaw: float) -> str:
        """MJCF for the car. Joints use ``ref`` so that qpos is the world pose.

        The body is never rotated: the yaw is a joint, set through qpos (the ``init``
        keyframe, :func:`rmpc_jax.scene.initial_qpos`), so the template and posed models
        agree and scenes of one template share their MJX sparsity; ``yaw`` is unused.
        """
        del yaw
        lc = p.length - p.bumper_depth  # chassis length
        i_xx = p.mass * (p.width**2 + 0.04**2) / 12
        i_yy = p.mass * (p.length**2 + 0.04**2) / 12
        i_zz = p.mass * (p.length**2 + p.width**2) / 12
        hz = CONTACT_HALF_HEIGHT
        return (
            f'<body name="robot" pos="{x:.9g} {y:.9g} {CONTACT_Z}">\n'
            f'  <joint name="robot_x" type="slide" axis="1 0 0" ref="{x:.9g}"/>\n'
            f'  <joint name="robot_y" type="slide" axis="0 1 0" ref="{y:.9g}"/>\n'
            '  <joint name="robot_yaw" type="hinge" axis="0 0 1"/>\n'
            f'  <inertial pos="0 0 0" mass="{p.mass}" diaginertia="{i_xx:.6g} {i_yy:.6g} {i_zz:.6g}"/>\n'
            f'  <geom name="robot_chassis" type="box" size="{lc / 2:.9g} {p.width / 2:.9g} {hz}" '
            f'pos="{-p.bumper_depth / 2:.9g} 0 0" contype="0" conaffinity="0" rgba="0.2 0.3 0.9 1"/>\n'
            f'  <geom name="robot_bumper" type="box" size="{p.bumper_depth / 2:.9g} '
            f'{p.bumper_width / 2:.9g} {hz}" pos="{p.bumper_x:.9g} 0 0" contype="0" '
            'conaffinity="0" rgba="0.1 0.1 0.1 1"/>\n'
            f'  <site name="robot_rear_axle" pos="{p.rear_axle:.9g} 0 0"/>\n'
            "</body>\n"
        )

    @staticmethod
    def collision_geoms() -> tuple[str, ...]:
        """Names of the robot geoms that get a contact pair with every object."""
        return ("robot_bumper", "robot_chassis")

    @staticmethod
    def mjcf_actuators(p: RcCarParams) -> str:
        """Rear-axle longitudinal and lateral velocity actuators, and the yaw-rate actuator."""
        f = f'forcerange="{-p.max_force} {p.max_force}"'
        w = p.max_yaw_rate
        return (
            f'<velocity name="robot_v" site="robot_rear_axle" gear="1 0 0 0 0 0" kv="{p.kv}" '
            f'ctrlrange="{-p.max_speed} {p.max_speed}" {f}/>\n'
            f'<velocity name="robot_lateral" site="robot_rear_axle" gear="0 1 0 0 0 0" '
            f'kv="{p.kv_lateral}" {f}/>\n'
            f'<velocity name="robot_yaw_rate" joint="robot_yaw" kv="{p.kv_yaw}" '
            f'ctrlrange="{-w:.9g} {w:.9g}" forcerange="{-p.max_torque} {p.max_torque}"/>\n'
        )

    @staticmethod
    def control_point(qpos_r: jnp.ndarray, qvel_r: jnp.ndarray):
        """The footprint centre ``(pos (2,), vel (2,))`` from joint state ``(3,), (3,)``."""
        return qpos_r[:2], qvel_r[:2]

    @staticmethod
    def turning(p: RcCarParams) -> tuple[float, float]:
        """``(turn_radius, axle)``: ``L / tan(max_steer)`` and the rear axle's distance ``b``."""
        return p.wheelbase / math.tan(p.max_steer), p.reach

    @staticmethod
    def approach_speed(p: RcCarParams) -> float:
        """Cruise speed of RMPflow's approach with the default weights (m/s)."""
        return p.approach_speed

    @staticmethod
    def heading(qpos_r: jnp.ndarray, scene_yaw: jnp.ndarray) -> jnp.ndarray:
        """Current yaw of the footprint (): the hinge's qpos (world yaw)."""
        del scene_yaw
        return qpos_r[2]

    @staticmethod
    def point_to_command(p: RcCarParams, yaw, w, gear=None) -> tuple[jnp.ndarray, jnp.ndarray]:
        """Command ``(v, delta)`` whose control-point velocity is closest to ``w`` (2,).

        The projection of ``w`` onto the cone of reachable point velocities (class
        docstring); ``v`` is not yet limited. ``gear`` () picks the half of the double cone:
        +1 forward, -1 reverse, 0 (or None) the mapping's own rule (reverse only for a ``w``
        more than ``reverse_angle`` behind). With a gear against ``w`` the car drives in that
        gear at ``turn_speed |w|`` on full lock, braking first if it moves the other way.
        """
        h = jnp.stack([jnp.cos(yaw), jnp.sin(yaw)])
        x = jnp.dot(w, h)  # along the heading
        y = w[1] * h[0] - w[0] * h[1]  # to the left
        speed = jnp.sqrt(x * x + y * y + 1e-12)
        s = jnp.where(jnp.abs(jnp.arctan2(y, x)) > p.reverse_angle, -1.0, 1.0)
        if gear is not None:
            s = jnp.where(gear > 0, 1.0, jnp.where(gear < 0, -1.0, s))
        xs = s * x  # along the driving direction
        tan_max = math.tan(p.max_steer)
        beta = math.atan(p.reach * tan_max / p.wheelbase)
        inside = jnp.abs(y) * p.wheelbase <= xs * p.reach * tan_max
        ell = jnp.maximum(xs * math.cos(beta) + jnp.abs(y) * math.sin(beta), speed * p.turn_speed)
        v_s = jnp.where(inside, xs, ell * math.cos(beta))
        d_in = jnp.arctan2(y * p.wheelbase, jnp.where(inside, xs, 1.0) * p.reach)
        d_s = jnp.where(inside, d_in, jnp.sign(y) * p.max_steer)
        return s * v_s, s * jnp.clip(d_s, -p.max_steer, p.max_steer)

    @staticmethod
    def _action(p: RcCarParams, qpos_r, qvel_r, v_target, delta, dt: float) -> jnp.ndarray:
        """``(v, delta, a, omega)`` that moves toward ``v_target`` within the limits."""
        h = jnp.stack([jnp.cos(qpos_r[2]), jnp.sin(qpos_r[2])])
        v_now = jnp.dot(qvel_r[:2], h)
        a = jnp.clip((v_target - v_now) / dt, -p.max_accel, p.max_accel)
        v = jnp.clip(v_now + a * dt, -p.max_speed, p.max_speed)
        delta = jnp.clip(delta, -p.max_steer, p.max_steer)
        return jnp.stack([v, delta, a, v * jnp.tan(delta) / p.wheelbase])

    @staticmethod
    def accel_to_action(p: RcCarParams, qvel_r, accel, dt: float, qpos_r=None,
                        gear=None) -> jnp.ndarray:
        """Map an acceleration (2,) of the control point to ``u = (v, delta, a, omega)``.

        ``gear`` (): the gear of the approach plan (:func:`rmpc_jax.rmp.car.car_gear`; +1,
        -1, or 0/None for the mapping's own rule, :meth:`point_to_command`).
        """
        if qpos_r is None:
            raise ValueError("RcCar.accel_to_action: qpos_r is required (the car's yaw)")
        w = qvel_r[:2] + clip_norm(accel, p.max_accel) * dt
        v, delta = RcCar.point_to_command(p, qpos_r[2], w, gear)
        return RcCar._action(p, qpos_r, qvel_r, v, delta, dt)

    @staticmethod
    def command_to_action(p: RcCarParams, qpos_r, qvel_r, cmd, dt: float) -> jnp.ndarray:
        """Track a native command ``(v, delta)`` (2,) within the limits."""
        return RcCar._action(p, qpos_r, qvel_r, cmd[0], cmd[1], dt)

    @staticmethod
    def command_scale(p: RcCarParams) -> jnp.ndarray:
        """Typical magnitude of each native command component ``(v, delta)`` (2,)."""
        return jnp.array([p.max_speed, p.max_steer])

    @staticmethod
    def clip_command(p: RcCarParams, cmd: jnp.ndarray) -> jnp.ndarray:
        """Project native commands (..., 2) ``(v, delta)`` onto the limits."""
        lim = jnp.broadcast_to(jnp.array([p.max_speed, p.max_steer], cmd.dtype), cmd.shape)
        return jnp.clip(cmd, -lim, lim)

    @staticmethod
    def clip_action(p: RcCarParams, u: jnp.ndarray) -> jnp.ndarray:
        """Project an action (4,) onto the limits; ``omega`` follows from ``(v, delta)``."""
        v = jnp.clip(u[0], -p.max_speed, p.max_speed)
        delta = jnp.clip(u[1], -p.max_steer, p.max_steer)
        a = jnp.clip(u[2], -p.max_accel, p.max_accel)
        return jnp.stack([v, delta, a, v * jnp.tan(delta) / p.wheelbase])

    @staticmethod
    def within_limits(p: RcCarParams, u, rtol: float = 1e-5) -> jnp.ndarray:
        """Whether an action (4,) respects the limits and the bicycle relation (bool ())."""
        u = jnp.asarray(u)
        r = 1 + rtol
        omega = u[0] * jnp.tan(u[1]) / p.wheelbase
        return (
            (jnp.abs(u[0]) <= p.max_speed * r)
            & (jnp.abs(u[1]) <= p.max_steer * r)
            & (jnp.abs(u[2]) <= p.max_accel * r)
            & (jnp.abs(u[3] - omega) <= 1e-4 + rtol * jnp.abs(omega))
        )

    @staticmethod
    def action_to_ctrl(p: RcCarParams, u: jnp.ndarray) -> jnp.ndarray:
        """Actuator controls (3,): ``(v, 0, v tan(delta) / L)`` from the action's ``(v, delta)``."""
        return jnp.stack([u[0], jnp.zeros_like(u[0]), u[0] * jnp.tan(u[1]) / p.wheelbase])
