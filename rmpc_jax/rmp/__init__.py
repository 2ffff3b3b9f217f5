"""RMPflow acceleration field for planar pushing, with every node weight in one flat array.

:func:`rmp_accel` is the field: for one robot (:class:`RobotState`), one scene
(:class:`SceneState`) and one weight vector (W,) it returns the robot's acceleration (2,).
It is pure and shape-static; callers jit it and vmap it over K weight vectors and S scenes.

Modules, in the order the data flows:

* :mod:`~rmpc_jax.rmp.weights`: the weight layout :data:`WEIGHT_NAMES`, defaults and ranges,
  :func:`default_weights`, :func:`sample_weights`, :func:`unpack`.
* :mod:`~rmpc_jax.rmp.state`: :class:`RobotState`, :class:`SceneState`.
* :mod:`~rmpc_jax.rmp.tuning`: the fixed tuning constants, each documented once.
* :mod:`~rmpc_jax.rmp.geometry`: rounded-box footprints, their distances and jets.
* :mod:`~rmpc_jax.rmp.flow`: generic RMPflow (leaves, pullback, resolution) and
  :func:`navigation_accel`.
* :mod:`~rmpc_jax.rmp.push`: the push direction, its detour and face snapping, the push gates
  and the paper's pushing field.
* :mod:`~rmpc_jax.rmp.car`: the Reeds–Shepp pose approach of a car-like robot.
* :mod:`~rmpc_jax.rmp.field`: :func:`rmp_accel`, composed of the above, and
  :func:`rmp_accel_and_gear` (with a car's gear, for its action mapping).

Every public function and type is re-exported here, so ``from rmpc_jax import rmp;
rmp.rmp_accel(...)`` works; the tuning constants stay in :mod:`rmpc_jax.rmp.tuning`
(``rmp.tuning.MAX_SPEED``).
"""

from __future__ import annotations

from rmpc_jax.rmp import tuning
from rmpc_jax.rmp.car import approach_distance, car_approach, rear_axle_pose
from rmpc_jax.rmp.field import rmp_accel, rmp_accel_and_gear
from rmpc_jax.rmp.flow import (
    damping_group,
    distance_avoidance,
    goal_attractor,
    leaf_2d,
    leaves_1d,
    navigation_accel,
    obstacle_group,
    pullback,
    resolve,
    soft_normalize,
    solve_metric,
    sum_pullbacks,
)
from rmpc_jax.rmp.geometry import (
    footprint_distance,
    footprint_sdf,
    frame_axes,
    jet,
    pair_jet,
    ray_distance,
    robot_footprint,
    sdf_jet,
    support_distance,
)
from rmpc_jax.rmp.push import (
    PushGeometry,
    detour,
    push_direction,
    push_field,
    push_frame,
    push_gates,
    push_geometry,
    snap_direction,
)
from rmpc_jax.rmp.state import RobotState, SceneState
from rmpc_jax.rmp.via import Via, choose_via, via_poses
from rmpc_jax.rmp.weights import (
    DEFAULT_RANGES,
    LOG_UNIFORM,
    NUM_WEIGHTS,
    STAGE_RANGE,
    STREAM_TAG,
    STREAMS,
    WEIGHT_NAMES,
    WEIGHT_TABLE,
    default_weights,
    sample_weights,
    unpack,
    weight_noise,
)

__all__ = [
    "tuning",
    # weights and state
    "DEFAULT_RANGES",
    "LOG_UNIFORM",
    "NUM_WEIGHTS",
    "STAGE_RANGE",
    "STREAM_TAG",
    "STREAMS",
    "WEIGHT_NAMES",
    "WEIGHT_TABLE",
    "default_weights",
    "sample_weights",
    "unpack",
    "weight_noise",
    "RobotState",
    "SceneState",
    # geometry
    "footprint_distance",
    "footprint_sdf",
    "frame_axes",
    "jet",
    "pair_jet",
    "ray_distance",
    "robot_footprint",
    "sdf_jet",
    "support_distance",
    # generic RMPflow
    "damping_group",
    "distance_avoidance",
    "goal_attractor",
    "leaf_2d",
    "leaves_1d",
    "navigation_accel",
    "obstacle_group",
    "pullback",
    "resolve",
    "soft_normalize",
    "solve_metric",
    "sum_pullbacks",
    # push
    "PushGeometry",
    "detour",
    "push_direction",
    "push_field",
    "push_frame",
    "push_gates",
    "push_geometry",
    "snap_direction",
    # car
    "approach_distance",
    "car_approach",
    "rear_axle_pose",
    "Via",
    "choose_via",
    "via_poses",
    # field
    "rmp_accel",
    "rmp_accel_and_gear",
]

