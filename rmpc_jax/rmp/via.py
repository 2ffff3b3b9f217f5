"""A reposition leg for a car whose approach to its pre-push pose collides: a via pose.

The car's approach leaf (:func:`~rmpc_jax.rmp.car.car_plan`) drives the cheapest of the
``RS_WORDS`` shortest Reeds–Shepp words to the pre-push pose, each charged for the length
it drives in collision. Beside a target among obstacles every short word may cross the
target or an obstacle; their costs are then near-equal and the car dithers, its first gear
flipping every few steps (docs/results/push_plan_dev/README.md, the traces). A longer way
round is no word of the 12: it is two, through a pose away from the target. And where the
cheapest word reverses, re-choosing it every step lets the gear flip back and forth (the
trace of seed 72: 260 steps 0.3-0.4 m from the target on a clear 0.9 m approach).

:func:`choose_via` searches, once per control step, ``V`` via poses round the staged
pre-push pose (:func:`via_poses`) for the cheapest route ``car -> via -> staged pose``,
each leg the cheapest charged word, plus :data:`VIA_COST`; it takes the via only where the
route saves at least :data:`VIA_GAIN` over the direct approach and the car is not lined up.
Otherwise, where the direct approach's word reverses, its first cusp is the via: the car
holds that word's first move to its end. The last step's via is kept while its route costs
at most :data:`VIA_HOLD` more than the best other, until it is reached.
The field then drives to the via until within ``VIA_REACHED`` of it (``SceneState.via``),
and on to the pre-push pose from there; in a look-ahead too, so the imagined rollouts take
the same route. The push plan runs it for a car (:func:`rmpc_jax.planners.with_push_plan`).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from rmpc_jax import reeds_shepp
from rmpc_jax.rmp.car import charged_words, line_up, pose_point, rear_axle_pose
from rmpc_jax.rmp.geometry import robot_footprint
from rmpc_jax.rmp.push import push_geometry
from rmpc_jax.rmp.state import RobotState, SceneState
from rmpc_jax.rmp.tuning import RS_SKIP, VIA_REACHED
from rmpc_jax.rmp.weights import unpack
from rmpc_jax.vec import perp

VIA_DISTANCES = (0.5, 0.9)  # m: the via poses' distances from the staged pre-push pose
VIA_ANGLES = (0.0, 45.0, -45.0, 90.0, -90.0)  # deg: their bearings, from straight behind it
VIA_COST = 0.3  # m: the price of a reposition (a stop and a second word)
VIA_GAIN = 0.2  # m: a via is taken only where its route costs this much less than the direct one
VIA_HOLD = 0.2  # m: the last step's via is kept while it costs at most this more than the best


class Via(NamedTuple):
    """A car's via pose for one control step.

    Attributes:
      pose: (3,) the via pose ``x, y, yaw`` of the rear axle.
      on: () bool, whether the approach drives to it first.
      kind: () int32, why: 0 none, 1 round the obstacles (:func:`via_poses`), 2 the first
        cusp of the direct approach's word, 3 the last step's via, held.
      direct: () the cost of the direct approach (m, charged for collisions).
      cost: () the cost of the route through the via (m; the direct one's where it is off).
    """

    pose: jax.Array
    on: jax.Array
    kind: jax.Array
    direct: jax.Array
    cost: jax.Array

    def scene_via(self) -> jax.Array:
        """(4,) ``x, y, yaw, on``: ``SceneState.via`` and the push plan's state."""
        return jnp.concatenate([self.pose, self.on.astype(self.pose.dtype)[None]])


NO_VIA = (0.0, 0.0, 0.0, 0.0)  # SceneState.via of no via: off


def via_poses(staged: jax.Array) -> jax.Array:
    """(V, 3) via poses round the staged pose ``x, y, yaw`` (3,), ``V = 2 D A``.

    At each distance of :data:`VIA_DISTANCES` and bearing of :data:`VIA_ANGLES` (0: straight
    behind the pose, against its heading; positive to its left), two headings: facing the
    staged pose, and parallel to it.
    """
    u = jnp.stack([jnp.cos(staged[2]), jnp.sin(staged[2])])
    a = jnp.deg2rad(jnp.asarray(VIA_ANGLES, staged.dtype))  # (A,)
    towards = jnp.cos(a)[:, None] * u[None] + jnp.sin(a)[:, None] * perp(u)[None]  # (A, 2): via -> pose
    d = jnp.asarray(VIA_DISTANCES, staged.dtype)  # (D,)
    pos = staged[None, None, :2] - d[:, None, None] * towards[None]  # (D, A, 2)
    facing = jnp.broadcast_to(jnp.arctan2(towards[:, 1], towards[:, 0]), pos.shape[:2])  # (D, A)
    parallel = jnp.broadcast_to(staged[2], pos.shape[:2])
    yaw = jnp.stack([facing, parallel])  # (2, D, A)
    pos = jnp.broadcast_to(pos[None], (2, *pos.shape))
    return jnp.concatenate([pos, yaw[..., None]], axis=-1).reshape(-1, 3)


def choose_via(robot: RobotState, scene: SceneState, weights: jax.Array,
               prev: jax.Array | None = None) -> Via:  # fmt: skip
    """The via pose of this control step (module docstring), for a car (``robot.turn_radius``).

    In order: the last step's via while it is on, not reached, and its route costs at most
    :data:`VIA_HOLD` more than the best other; else the cheapest pose round the obstacles
    where it saves :data:`VIA_GAIN` over the direct approach; else the first cusp of the
    direct approach's cheapest word, if it reverses (so that the car drives that word's
    first move to its end instead of re-choosing its gear every step); else none. Never
    while the car is lined up.

    Args:
      robot: the car, with ``yaw``, ``half``, ``turn_radius`` and ``axle``.
      scene: target, obstacles and the goal the field pushes toward (``via`` is not read).
      weights: (W,) the field's weights (``stage_distance``, ``obstacle_margin``, the push
        geometry's), as the robot drives them.
      prev: (4,) the last step's :meth:`Via.scene_via`, or None (:data:`NO_VIA`).
    """
    w = unpack(weights)
    pose_r, shape_r = robot_footprint(robot)
    geo = push_geometry(robot, scene, pose_r, shape_r, w)
    p_pre, u = pose_point(robot, geo), geo.u
    g_line = line_up(robot, p_pre, u, geo.slack, w)
    _, start = rear_axle_pose(robot)
    heading = jnp.arctan2(u[1], u[0])[None]
    staged = jnp.concatenate([p_pre - (robot.axle + w["stage_distance"]) * u, heading])
    margin = w["obstacle_margin"]
    prev = jnp.asarray(NO_VIA if prev is None else prev, start.dtype)

    def cheapest(a, b):
        return jnp.min(charged_words(robot, scene, a, b, margin)[1])

    def reached(pose):  # (3,) or (4,) pose
        return jnp.linalg.norm(pose[:2] - start[:2]) <= VIA_REACHED

    words, costs = charged_words(robot, scene, start, staged, margin)
    i = jnp.argmin(costs)
    direct = costs[i]
    cusp, reverses = reeds_shepp.first_cusp(start, jax.tree.map(lambda x: x[i], words),
                                            robot.turn_radius, RS_SKIP)  # fmt: skip
    vias = via_poses(staged)  # (V, 3)
    leg1 = jax.vmap(cheapest, (None, 0))(start, vias)  # (V,)
    leg2 = jax.vmap(cheapest, (0, None))(vias, staged)  # (V,)
    ring = jnp.where(jax.vmap(reached)(vias), jnp.inf, leg1 + leg2 + VIA_COST)  # (V,)
    b = jnp.argmin(ring)
    held = cheapest(start, prev[:3]) + cheapest(prev[:3], staged)
    keep = (prev[3] > 0.5) & ~reached(prev) & (held <= jnp.minimum(direct, ring[b]) + VIA_HOLD)
    round_ = ring[b] <= direct - VIA_GAIN
    at_cusp = reverses & ~reached(cusp)
    kind = jnp.where(keep, 3, jnp.where(round_, 1, jnp.where(at_cusp, 2, 0)))
    kind = jnp.where(g_line < 0.5, kind, 0).astype(jnp.int32)
    pose = jnp.where(kind == 3, prev[:3], jnp.where(kind == 1, vias[b], cusp))
    cost = jnp.where(kind == 3, held, jnp.where(kind == 1, ring[b], direct))
    return Via(pose, kind > 0, kind, direct, cost)


def via_numpy(staged) -> np.ndarray:
    """:func:`via_poses` by loops, a NumPy reference for the tests."""
    x, y, yaw = (float(v) for v in staged)
    out = []
    for heading in ("facing", "parallel"):
        for d in VIA_DISTANCES:
            for a in VIA_ANGLES:
                bearing = yaw + np.deg2rad(a)  # the direction from the via to the pose
                px, py = x - d * np.cos(bearing), y - d * np.sin(bearing)
                out.append((px, py, bearing if heading == "facing" else yaw))
    return np.asarray(out)
