"""The traced per-scene arrays and the physics constants of the planning model.

It imports nothing but JAX, so the jitted planners can depend on it without pulling in
the host-side scene code (parsing, MJCF, ``mujoco``).

Solver: Newton with ``SOLVER_ITERATIONS = 6`` iterations and ``LS_ITERATIONS = 10``
line-search iterations. Measured on a sliding push against a 100-iteration solve:
6 iterations agree to 1e-16, 4 drift by 1.8 mm, 3 by 5.6 mm and 2 by 16 cm;
``tests/test_scene.py`` keeps the 1 mm bound. Fewer than 10 line-search iterations leave
the joint-friction constraint unconverged: a released object keeps creeping by ~1 cm/s
(measured with 4-8).
"""

from __future__ import annotations

import dataclasses

import jax

TIMESTEP = 0.02  # physics step (s)
SOLVER_ITERATIONS = 6
LS_ITERATIONS = 10
GRAVITY = 9.81
CONTACT_SOLREF = "0.04 1"  # time constant = 2 * TIMESTEP, the stable minimum


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SceneArrays:
    """Per-scene arrays the planners need beyond the MJX model (all traced).

    Attributes:
      goal: (2,) goal position of the target centre.
      tolerance: () success radius.
      shapes: (N, 3) footprint ``(hx, hy, r)`` of each object, compiled order (target first).
      radii: (N,) bounding radius of each footprint.
      robot_radius: () bounding radius of the robot footprint.
      robot_half: (2,) half extents of the robot footprint in the robot's frame.
      robot_yaw: () the robot's yaw in the scene (fixed for the pusher).
      via: (4,) a car's via pose ``x, y, yaw, on`` for the field (``SceneState.via``), set
        for one step by the push plan (:func:`rmpc_jax.planners.with_push_plan`); None in
        a compiled scene.
    """

    goal: jax.Array
    tolerance: jax.Array
    shapes: jax.Array
    radii: jax.Array
    robot_radius: jax.Array
    robot_half: jax.Array
    robot_yaw: jax.Array
    via: jax.Array | None = None
