"""What every planner shares: the traced scene inputs, observations and the static spec.

A planner is an ``(init, step)`` pair of pure functions, as in optax; the caller jits::

    planner = make_planner(compiled_scene, "rmpc", samples=64, horizon=20)
    init, step = jax.jit(planner.init), jax.jit(planner.step)
    state = init(key, scene_params(compiled_scene))     # or the params of another scene
    action, state = step(state, observation)

Pass the params to the jitted ``init``: the state is then placed where they are, as
``step`` returns it, and the second ``step`` does not compile again
(:mod:`rmpc_jax.loop.jitted`; ``planner.init(key)`` alone falls back to the planner's scene).
:class:`Observation` and :func:`observe` live in :mod:`rmpc_jax.planners.observation`.

``action`` is the robot kind's ``u`` (4,): the paper's ``(vx, vy, ax, ay)`` for the pusher,
``(v, delta, a, omega)`` for the RC car (:mod:`rmpc_jax.robots`). Everything that changes from scene to
scene of one template (the MJX model's values, the goal, footprints, the initial state)
lives in :class:`SceneParams` inside the state, so jitted planners never recompile between
scenes of a template. Everything Python branches on (robot kind, K, H, N, substeps) is in
the static :class:`Spec`.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from rmpc_jax import rmp
from rmpc_jax.physics.rollout import DEFAULT_SUBSTEPS, Task
from rmpc_jax.planners.observation import Observation
from rmpc_jax.scene import CompiledScene
from rmpc_jax.scene.arrays import TIMESTEP, SceneArrays


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SceneParams:
    """Traced per-scene inputs of a planner.

    Attributes:
      model: ``mjx.Model`` of the scene's template with this scene's parameters (the MJX
        world of an episode steps it).
      data: ``mjx.Data`` at the scene's initial state.
      arrays: goal, tolerance and footprints (:class:`rmpc_jax.scene.SceneArrays`).
      plan_model: the look-ahead's ``mjx.Model`` when it differs from ``model`` (pruned
        contact pairs, ``compile_scene(prune_obstacle_pairs=True)``), else None.
      plan_data: its initial ``mjx.Data``, or None.
    """

    model: Any
    data: Any
    arrays: SceneArrays
    plan_model: Any = None
    plan_data: Any = None

    def lookahead_model(self):
        """``(mjx.Model, mjx.Data)`` the planners imagine with."""
        if self.plan_model is None:
            return self.model, self.data
        return self.plan_model, self.plan_data


class Planner(NamedTuple):
    """A planner: ``state = init(key[, params])``; ``action, state = step(state, obs)``.

    ``observes`` is False for a planner whose ``step`` never reads its observation
    (``open_loop`` replays the plan of its ``init``): its episodes are the same whatever it
    is shown, so an evaluation need not perceive the world for it.
    """

    init: Callable[..., Any]
    step: Callable[[Any, Observation], tuple[jax.Array, Any]]
    spec: "Spec"
    observes: bool = True


@dataclasses.dataclass(frozen=True)
class Spec:
    """Static description of a template, hashable (safe to close over in jitted code).

    Attributes:
      robot: robot-kind class (:mod:`rmpc_jax.robots`).
      robot_params: its parameter dataclass.
      robot_qpos: robot qpos addresses.
      object_qpos: (N, 3) object qpos addresses as nested tuples.
      substeps: S, physics steps per control step of the world, of the scene's timestep
        (:data:`rmpc_jax.scene.arrays.TIMESTEP`); the control period is ``dt``.
      lookahead_substeps: S_L, physics steps per control step in the look-ahead, each of
        ``dt / S_L`` (:func:`lookahead_model`): a longer timestep for a cheaper imagined
        push (docs/benchmarks.md, "A longer look-ahead timestep"); None (the default) is
        ``substeps``, the world's own timestep, and becomes it.
      pose_approach: a robot that turns (the RC car) approaches the target along
        Reeds–Shepp paths to the pre-push pose (:func:`rmpc_jax.rmp.car_approach`) instead
        of the point attractor, and its action mapping drives in the plan's gear
        (:func:`rmpc_jax.rmp.car.car_gear`); :func:`make_spec` turns it on for such a robot
        unless told otherwise (docs/rccar.md).
    """

    robot: Any
    robot_params: Any
    robot_qpos: tuple[int, ...]
    object_qpos: tuple[tuple[int, int, int], ...]
    substeps: int = DEFAULT_SUBSTEPS
    pose_approach: bool = False
    lookahead_substeps: int | None = None

    def __post_init__(self):
        if self.lookahead_substeps is None:
            object.__setattr__(self, "lookahead_substeps", self.substeps)

    @property
    def dt(self) -> float:
        """Control period in seconds."""
        return self.substeps * TIMESTEP

    @property
    def lookahead_timestep(self) -> float:
        """The look-ahead's physics timestep in seconds, ``dt / lookahead_substeps``."""
        return self.dt / self.lookahead_substeps

    @property
    def num_objects(self) -> int:
        """N."""
        return len(self.object_qpos)

    def oq(self) -> np.ndarray:
        """Object qpos addresses (N, 3) as an integer array."""
        return np.asarray(self.object_qpos, np.int32)

    def rq(self) -> np.ndarray:
        """Robot qpos addresses (nr,) as an integer array."""
        return np.asarray(self.robot_qpos, np.int32)


def make_spec(compiled: CompiledScene, substeps: int = DEFAULT_SUBSTEPS,
              pose_approach: bool | None = None, lookahead_substeps: int | None = None) -> Spec:
    """The static spec of a compiled scene's template.

    ``pose_approach``: None (the default) is on for a robot that turns and off otherwise;
    False keeps a car on the point attractor and the mapping's own gear.
    ``lookahead_substeps``: S_L of :class:`Spec` (None: ``substeps``).
    """
    turns = compiled.robot.turning(compiled.robot_params) is not None
    if pose_approach is None:
        pose_approach = turns
    if substeps < 1:
        raise ValueError(f"substeps: must be >= 1, got {substeps}")
    if lookahead_substeps is not None and not (
        isinstance(lookahead_substeps, (int, np.integer)) and not isinstance(lookahead_substeps, bool)
        and lookahead_substeps >= 1
    ):  # fmt: skip
        raise ValueError(
            f"lookahead_substeps: must be an integer >= 1 or None, got {lookahead_substeps!r}"
        )
    if pose_approach and not turns:
        raise ValueError(
            f"pose_approach: only for a robot that turns (rccar), not {compiled.robot.name!r}"
        )
    return Spec(
        robot=compiled.robot,
        robot_params=compiled.robot_params,
        robot_qpos=tuple(int(i) for i in compiled.robot_qpos),
        object_qpos=tuple(tuple(int(i) for i in row) for row in compiled.object_qpos),
        substeps=substeps,
        pose_approach=bool(pose_approach),
        lookahead_substeps=None if lookahead_substeps is None else int(lookahead_substeps),
    )


def scene_params(compiled: CompiledScene) -> SceneParams:
    """The traced inputs of one compiled scene."""
    return SceneParams(
        compiled.mjx_model, compiled.mjx_data, compiled.arrays,
        compiled.plan_model, compiled.plan_data,
    )  # fmt: skip


def rmp_inputs(spec: Spec, arrays: SceneArrays, qpos: jax.Array, qvel: jax.Array,
               turning: bool | None = None):
    """RMPflow's view of a joint state: ``(RobotState, SceneState)``.

    ``turning``: give a robot that turns its turning radius and axle (``RobotState``);
    ``None`` follows ``spec.pose_approach``.
    """
    rq = spec.rq()
    pos, vel = spec.robot.control_point(qpos[rq], qvel[rq])
    objs = qpos[spec.oq()]  # (N, 3)
    turning = spec.pose_approach if turning is None else turning
    turn = spec.robot.turning(spec.robot_params) if turning else None
    robot = rmp.RobotState(
        pos,
        vel,
        arrays.robot_radius,
        half=arrays.robot_half,
        yaw=spec.robot.heading(qpos[rq], arrays.robot_yaw),
        faces=spec.robot.FIXED_FACES,
        turn_radius=None if turn is None else jnp.float32(turn[0]),
        axle=None if turn is None else jnp.float32(turn[1]),
    )
    scene = rmp.SceneState(
        target_pose=objs[0],
        target_shape=arrays.shapes[0],
        obstacle_pose=objs[1:],
        obstacle_shape=arrays.shapes[1:],
        goal=arrays.goal,
        via=arrays.via,
    )
    return robot, scene


def task(spec: Spec, arrays: SceneArrays) -> Task:
    """The look-ahead's :class:`~rmpc_jax.physics.rollout.Task` for a scene: qpos addresses and goal."""
    return Task(spec.oq(), spec.rq(), arrays.goal, arrays.radii)


def field_weights(spec: Spec, weights: jax.Array) -> jax.Array:
    """RMPflow's weights (W,) as the robot drives them, at its own approach speed.

    A robot with an ``approach_speed`` (the RC car) gets ``approach_gain`` scaled by
    ``approach_speed`` over the default weights' ``approach_gain / approach_damping``
    (0.25 m/s, tuned for the pusher), so that the default weights approach at that speed and
    sampled ones in proportion; the weights of a robot without one are returned as given.
    """
    speed = spec.robot.approach_speed(spec.robot_params)
    if speed is None:
        return weights
    default = {row[0]: row[1] for row in rmp.WEIGHT_TABLE}
    scale = float(speed) * default["approach_damping"] / default["approach_gain"]
    if scale == 1.0:
        return weights
    return weights.at[rmp.WEIGHT_NAMES.index("approach_gain")].multiply(scale)


def rmp_policy(spec: Spec, arrays: SceneArrays):
    """The RMPflow policy ``(qpos, qvel, t, weights (W,)) -> action (4,)`` for look-aheads.

    The weights go through :func:`field_weights`; with ``spec.pose_approach`` the mapping
    drives in the gear of the approach plan (:func:`rmpc_jax.rmp.car.car_gear`, from the
    field's own plan: :func:`rmpc_jax.rmp.rmp_accel_and_gear`).
    """

    def policy(qpos, qvel, t, weights):
        robot, scene = rmp_inputs(spec, arrays, qpos, qvel)
        weights = field_weights(spec, weights)
        # One evaluation of the car's approach plan for both (rmp.rmp_accel_and_gear); gear
        # is None without the pose approach (rmp_inputs gives the robot no turn_radius).
        accel, gear = rmp.rmp_accel_and_gear(robot, scene, weights)
        rq = spec.rq()
        return spec.robot.accel_to_action(
            spec.robot_params, qvel[rq], accel, spec.dt, qpos_r=qpos[rq], gear=gear
        )

    return policy


def approach_potential(spec: Spec, arrays: SceneArrays, scale: float):
    """``(qpos, qvel) -> Phi``: ``-scale * rmp.approach_distance`` for RMPC's reward shaping.

    A robot that turns is measured along Reeds–Shepp paths whether or not the field's
    approach is the pose approach.
    """

    def potential(qpos, qvel):
        robot, scene = rmp_inputs(spec, arrays, qpos, qvel, turning=True)
        return -scale * rmp.approach_distance(robot, scene)

    return potential


def controller(spec: Spec):
    """``(qpos, qvel, action) -> ctrl``: the robot kind's actuator mapping."""
    return lambda qpos, qvel, u: spec.robot.action_to_ctrl(spec.robot_params, u)


def lookahead_model(spec: Spec, params: SceneParams):
    """The ``mjx.Model`` the look-ahead steps ``spec.lookahead_substeps`` times a control step.

    The scene's planning model (``params.lookahead_model()``) with its timestep set to
    ``spec.lookahead_timestep``; the model itself where that is the scene's timestep. The
    C look-ahead (:mod:`rmpc_jax.physics.c`) reads the timestep from this traced model as
    it reads every other value. MuJoCo keeps a contact's time constant at two timesteps or
    more (``refsafe``), so a longer timestep also softens the imagined contacts.
    """
    model = params.lookahead_model()[0]
    if spec.lookahead_substeps == spec.substeps:
        return model
    timestep = jnp.asarray(spec.lookahead_timestep, jnp.result_type(model.opt.timestep))
    return model.replace(opt=model.opt.replace(timestep=timestep))


def start_data(params: SceneParams, obs: Observation):
    """An ``mjx.Data`` of the look-ahead model at the observed state."""
    return params.lookahead_model()[1].replace(qpos=obs.qpos, qvel=obs.qvel)


def check_positive(**kw) -> None:
    """Raise ``ValueError`` naming the first non-positive integer config field."""
    for k, v in kw.items():
        if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < 1:
            raise ValueError(f"{k}: must be a positive integer, got {v!r}")


def is_number(v) -> bool:
    """Whether ``v`` is a real number (int or float, NumPy's too), not a bool."""
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
