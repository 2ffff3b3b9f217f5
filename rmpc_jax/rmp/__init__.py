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
* :mod:`~rmpc_jax.rmp.field`: :func:`rmp_accel`, composed of the above.

Every public name is re-exported here, so ``from rmpc_jax import rmp; rmp.rmp_accel(...)``
works.
"""

from __future__ import annotations

from rmpc_jax.rmp.car import approach_distance, car_approach, rear_axle_pose
from rmpc_jax.rmp.field import rmp_accel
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
from rmpc_jax.rmp.tuning import (
    ATTRACTOR_SIGMA,
    ATTRACTOR_SOFTNESS,
    AVOID_ZMIN,
    CONTACT_FAR,
    CONTACT_NEAR,
    COS_FRONT,
    DETOUR_MAX,
    FACE_HYSTERESIS,
    FIELD_REACH,
    FIELD_SOFTNESS,
    GOAL_FALLBACK,
    LINE_ACROSS_IN,
    LINE_ACROSS_OUT,
    LINE_AHEAD,
    LINE_COS_IN,
    LINE_COS_OUT,
    MAX_ACCEL,
    MAX_CURVATURE,
    MAX_SPEED,
    METRIC_FLOOR,
    OFFSET_RAMP,
    ORBIT_ANGLE,
    PINV_RTOL,
    RS_BRAKE,
    RS_COLLISION_COST,
    RS_CREEP,
    RS_FINAL,
    RS_GEAR,
    RS_SAMPLES,
    RS_SKIP,
    RS_SOFT,
    SIN_CONE_IN,
    SIN_CONE_OUT,
    SMAX_T,
    V_APPROACH,
    V_OFF,
)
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
from rmpc_jax.vec import TINY

__all__ = [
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
    # field
    "rmp_accel",
    # tuning constants
    "ATTRACTOR_SIGMA",
    "ATTRACTOR_SOFTNESS",
    "AVOID_ZMIN",
    "CONTACT_FAR",
    "CONTACT_NEAR",
    "COS_FRONT",
    "DETOUR_MAX",
    "FACE_HYSTERESIS",
    "FIELD_REACH",
    "FIELD_SOFTNESS",
    "GOAL_FALLBACK",
    "LINE_ACROSS_IN",
    "LINE_ACROSS_OUT",
    "LINE_AHEAD",
    "LINE_COS_IN",
    "LINE_COS_OUT",
    "MAX_ACCEL",
    "MAX_CURVATURE",
    "MAX_SPEED",
    "METRIC_FLOOR",
    "OFFSET_RAMP",
    "ORBIT_ANGLE",
    "PINV_RTOL",
    "RS_BRAKE",
    "RS_COLLISION_COST",
    "RS_CREEP",
    "RS_FINAL",
    "RS_GEAR",
    "RS_SAMPLES",
    "RS_SKIP",
    "RS_SOFT",
    "SIN_CONE_IN",
    "SIN_CONE_OUT",
    "SMAX_T",
    "TINY",
    "V_APPROACH",
    "V_OFF",
]

