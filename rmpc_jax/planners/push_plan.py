"""A push plan of legs around the obstacles: the sub-goal that RMPflow and the look-ahead follow.

Where an obstacle stands in the straight push from the target to the goal, the field alone
grinds the target along it (docs/rccar.md). :func:`plan_legs` plans the target's path
instead: one to three straight push legs, ``target -> w1 -> w2 -> goal``, through waypoints
placed round each obstacle's inflated footprint, such that

* the disc the target sweeps (its bounding radius plus ``margin``) clears every obstacle
  on every leg; a target already closer to an obstacle than that may only move away from
  it on its first leg (a push that slides it off);
* every leg starts from a free pre-push pose: the robot's disc behind the leg's start, along
  the leg, clears every obstacle (a leg whose pre-push pose is occupied is no leg);
* the plan is the cheapest of all such paths, by length plus :data:`LEG_COST` for each
  leg after the first (a reposition: the robot leaves the target and re-approaches it).

A line is a leg the car can hold while pushing at any turning radius, so legs are lines and
the turns happen between legs, at a waypoint, by repositioning. The planner aims at the
farthest point along the plan that the target can be pushed to straight from where it is
(:attr:`LegPlan.aim`: the first waypoint at first, then sliding along the next leg as it
comes into view), so the push bends round a waypoint instead of stopping at it
(:func:`with_push_plan`): the planner is run with the scene's goal replaced by the aim, so
that the field pushes toward it and the look-ahead scores progress toward it;
success is still measured on the true goal, by the world. Without a plan (no obstacle, the
straight push clear, or no path at all) the sub-goal is the goal: the planner is today's.
The plan is made anew every control step from the observed poses, in JAX, with fixed
shapes (``M`` obstacles give ``P = M R C`` waypoints and ``1 + P + P^2`` paths); the first
waypoint of the last step's plan is kept in the planner state and kept on while its path
costs at most :data:`HOLD` more than the best, so that two near-equal ways round an
obstacle do not alternate; a straight push to the goal, once chosen, is kept while the
target's sweep clears the obstacles by :data:`HELD_MARGIN` (not :data:`MARGIN`), so that a
push that passes an obstacle near the goal is not turned into a detour at its end.

A robot without the pose approach (the pusher) drops the plan for the rest of the episode
once its target, after it first moved, has stalled for :data:`PATIENCE` control steps
(longer than a reposition round it at the pusher's 0.3 m/s; not moved by
:data:`rmpc_jax.planners.escape.ESCAPE_MOVED` with the robot near it,
:func:`rmpc_jax.planners.escape.stall_count`): a target pushed into an obstacle's margin may
by the leg rule only move away from it, and where the robot cannot reach that leg's pre-push
pose the push stops; without the plan the planner is today's, which pushes the target past
the obstacle. A car keeps its plan: its stalls are re-approaches, and it has the escape.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from rmpc_jax import rmp
from rmpc_jax.planners.base import Planner, Spec, field_weights, rmp_inputs
from rmpc_jax.planners.escape import stall_count
from rmpc_jax.rmp.via import NO_VIA

WAYPOINTS_PER_OBSTACLE = 12  # C: waypoints on each regular polygon round an inflated obstacle
RINGS = (1.0, 1.6)  # the polygons' sizes, of the least that clears the obstacle
MARGIN = 0.03  # m: clearance of the target's swept disc from every obstacle footprint
LEG_COST = 0.25  # m: the price of a reposition (each leg after the first)
HOLD = 0.10  # m: the last plan's first waypoint is kept while it costs at most this more
HELD_MARGIN = 0.0  # m: the straight push, once chosen, is kept while its sweep clears by this
AIM_POINTS = 16  # points on each later leg tested for a clear push from the target (the aim)
STANDOFF = 0.02  # m: the pre-push pose's gap between robot and target discs
PATIENCE = 30  # control steps (3 s) of a stalled target, once pushed, after which the plan is dropped


class LegPlan(NamedTuple):
    """A plan of push legs for one scene.

    Attributes:
      subgoal: (2,) where the first leg ends (the goal when there is no plan).
      aim: (2,) the farthest point along the plan's later legs that the target can be pushed
        to straight from where it is (its sweep and pre-push pose clear, as a leg's): the
        sub-goal the planner pushes toward, which slides from the first waypoint along the
        next leg as it comes into view, so the push turns round the waypoint instead of
        stopping at it. The subgoal where nothing past it is clear; the goal without a plan.
      first: () index of the first waypoint in the ``(P,)`` waypoints; -1: straight to the goal.
      legs: () number of legs, 1 to 3; 0: no path clears the obstacles (subgoal is the goal).
      cost: () the plan's length plus its legs' cost (inf without a plan).
      waypoints: (P, 2) every waypoint considered.
    """

    subgoal: jax.Array
    aim: jax.Array
    first: jax.Array
    legs: jax.Array
    cost: jax.Array
    waypoints: jax.Array


def waypoints(centres: jax.Array, inflated: jax.Array, count: int = WAYPOINTS_PER_OBSTACLE) -> jax.Array:
    """(M R C, 2) waypoints: regular ``C``-gons round each inflated obstacle disc, ``R`` of them.

    The inner polygon's edges are tangent to a disc ``1 mm`` wider than the inflated one, so
    a leg along an edge, between two neighbouring waypoints, clears the obstacle; the outer
    ones (:data:`RINGS`) give the legs that pass a row of obstacles, or a corner, in one.
    """
    angles = 2.0 * jnp.pi * jnp.arange(count) / count  # (C,)
    ring = (inflated + 1e-3) / jnp.cos(jnp.pi / count)  # (M,)
    offsets = jnp.stack([jnp.cos(angles), jnp.sin(angles)], axis=-1)  # (C, 2)
    scale = jnp.asarray(RINGS, jnp.float32)  # (R,)
    radius = ring[:, None, None, None] * scale[None, :, None, None]  # (M, R, 1, 1)
    return (centres[:, None, None, :] + radius * offsets[None, None]).reshape(-1, 2)


def segment_distance(a: jax.Array, b: jax.Array, c: jax.Array) -> jax.Array:
    """Distance from point ``c`` (..., 2) to the segment ``a b`` (..., 2), broadcast."""
    ab = b - a
    t = jnp.clip(jnp.sum((c - a) * ab, -1) / jnp.maximum(jnp.sum(ab * ab, -1), 1e-12), 0.0, 1.0)
    return jnp.linalg.norm(a + t[..., None] * ab - c, axis=-1)


def leg_clear(a, b, centres, inflated, start_gap, radii, standoff, robot_radius, robot_half=None,
              posed_check=True):  # fmt: skip
    """Whether the leg ``a -> b`` (..., 2) may be pushed: swept disc and pre-push pose clear.

    Args:
      a: (..., 2) the leg's start.
      b: (..., 2) the leg's end.
      centres: (M, 2) obstacle centres.
      inflated: (M,) the least distance of the target's centre from each obstacle centre.
      start_gap: (M,) the distance of the leg's start from each obstacle where it is the
        target's current position (a leg may start inside an inflated disc only there, and
        then only move away), else ``inflated``.
      radii: (M,) the obstacles' bounding radii.
      standoff: () distance from the target's centre to the robot's at the pre-push pose.
      robot_radius: () the robot's bounding radius: its disc at the pre-push pose clears
        every obstacle disc (a robot whose footprint keeps its yaw).
      robot_half: (2,) or None: the half extents of a robot that turns, which stands at the
        pre-push pose lined up with the leg: that box clears every obstacle disc instead.
      posed_check: False: the sweep alone (a push under way, its robot already at the pose).
    """
    a, b = jnp.broadcast_arrays(a, b)
    lead = (1,) * (a.ndim - 1)
    c = centres.reshape(lead + centres.shape)  # (1..., M, 2): ranks match, no promotion
    need = jnp.minimum(inflated, start_gap).reshape(lead + inflated.shape)  # (1..., M)
    swept = segment_distance(a[..., None, :], b[..., None, :], c)  # (..., M)
    u = (b - a) / jnp.maximum(jnp.linalg.norm(b - a, axis=-1, keepdims=True), 1e-9)
    pre = a - standoff * u  # (..., 2)
    d = c - pre[..., None, :]  # (..., M, 2)
    r = radii.reshape(lead + radii.shape)
    if robot_half is None:
        posed = jnp.linalg.norm(d, axis=-1) - robot_radius  # (..., M)
    else:
        ux, uy = u[..., None, 0], u[..., None, 1]  # (..., 1)
        along = d[..., 0] * ux + d[..., 1] * uy
        side = d[..., 1] * ux - d[..., 0] * uy
        out = jnp.stack([jnp.abs(along) - robot_half[0], jnp.abs(side) - robot_half[1]], axis=-1)
        posed = jnp.linalg.norm(jnp.maximum(out, 0.0), axis=-1)  # (..., M): box to centre
    return jnp.all((swept >= need - 1e-6) & ((posed >= r) | (not posed_check)), axis=-1)


def plan_legs(target: jax.Array, target_radius: jax.Array, centres: jax.Array,
              radii: jax.Array, goal: jax.Array, robot_radius: jax.Array,
              prev: jax.Array | int = -2, margin: float = MARGIN,
              robot_half: jax.Array | None = None) -> LegPlan:  # fmt: skip
    """The cheapest plan of one to three push legs from ``target`` to ``goal`` (module docstring).

    Args:
      target: (2,) the target's centre.
      target_radius: () its bounding radius.
      centres: (M, 2) obstacle centres (M >= 1).
      radii: (M,) their bounding radii.
      goal: (2,) the goal.
      robot_radius: () the robot's bounding radius (its pre-push pose).
      prev: () the last plan's ``first``, held on within :data:`HOLD` (-1: straight, then
        kept while its sweep clears the obstacles by :data:`HELD_MARGIN`, with no pre-push
        pose check: a push under way is not abandoned near the goal; -2: none).
      margin: clearance of the swept target disc (m).
      robot_half: (2,) half extents (along, across) of a robot that turns, lined up with the
        leg at its pre-push pose; None: the robot's disc (:func:`leg_clear`).
    """
    inflated = radii + target_radius + margin  # (M,)
    reach = robot_radius if robot_half is None else robot_half[0]
    standoff = target_radius + reach + STANDOFF
    w = waypoints(centres, inflated)  # (P, 2)
    here = jnp.linalg.norm(target[None] - centres, axis=-1)  # (M,): the start's own gaps
    wide = inflated  # a leg from a waypoint has no exemption

    def clear(a, b, gap):
        return leg_clear(a, b, centres, inflated, gap, radii, standoff, robot_radius, robot_half)

    def length(a, b):
        return jnp.linalg.norm(b - a, axis=-1)

    inf = jnp.float32(jnp.inf)
    # Direct, one waypoint (P,), two waypoints (P, P).
    direct = jnp.where(clear(target, goal, here), length(target, goal), inf)
    loose = radii + target_radius + HELD_MARGIN
    held_clear = leg_clear(target, goal, centres, loose, here, radii, standoff,
                           robot_radius, robot_half, posed_check=False)  # fmt: skip
    straight_held = jnp.asarray(prev, jnp.int32) == -1
    direct = jnp.where(straight_held & held_clear, length(target, goal), direct)
    t_w = jnp.where(clear(target[None], w, here), length(target[None], w), inf)  # (P,)
    w_g = jnp.where(clear(w, goal[None], wide), length(w, goal[None]), inf)  # (P,)
    w_w = jnp.where(clear(w[:, None], w[None, :], wide), length(w[:, None], w[None, :]), inf)
    one = t_w + w_g + LEG_COST  # (P,)
    two = t_w[:, None] + w_w + w_g[None, :] + 2 * LEG_COST  # (P, P)
    via = jnp.minimum(one, jnp.min(two, axis=1))  # (P,): the best plan through each first waypoint
    legs_via = jnp.where(one <= jnp.min(two, axis=1), 2, 3)  # (P,)
    costs = jnp.concatenate([direct[None], via])  # (1 + P,): index 0 is straight
    best = jnp.argmin(costs)
    held = jnp.asarray(prev, jnp.int32) + 1  # the last plan's entry of costs
    keep = (held >= 0) & (costs[jnp.clip(held, 0, costs.shape[0] - 1)] <= costs[best] + HOLD)
    pick = jnp.where(keep, held, best)
    feasible = jnp.isfinite(costs[pick])
    first = jnp.where(feasible, pick - 1, -1).astype(jnp.int32)
    subgoal = jnp.where(feasible & (first >= 0), w[jnp.maximum(first, 0)], goal)
    legs = jnp.where(feasible, jnp.where(pick == 0, 1, legs_via[jnp.maximum(pick - 1, 0)]), 0)
    # The later legs: w1 -> goal (two legs), or w1 -> w2 -> goal (three), sampled at
    # AIM_POINTS points each; the aim is the last of the leading points the target sees.
    i = jnp.maximum(first, 0)
    w1 = w[i]
    w2 = jnp.where(legs == 3, w[jnp.argmin(two[i])], goal)
    frac = jnp.arange(1, AIM_POINTS + 1, dtype=jnp.float32)[:, None] / AIM_POINTS  # (A, 1)
    later = jnp.concatenate([w1[None] + frac * (w2 - w1)[None], w2[None] + frac * (goal - w2)[None]])  # (2A, 2)
    seen = jnp.cumprod(clear(target[None], later, here).astype(jnp.int32))  # (2A,)
    count = jnp.sum(seen)
    aim = jnp.where(count > 0, later[jnp.maximum(count - 1, 0)], w1)
    aim = jnp.where(feasible & (first >= 0), aim, goal)
    return LegPlan(subgoal, aim, first, legs.astype(jnp.int32), costs[pick], w)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class PlannedState:
    """A planner's state with its push plan.

    Attributes:
      inner: the wrapped planner's state (its ``params`` hold the true goal).
      first: () the last plan's first waypoint (:attr:`LegPlan.first`; -2 before the first).
      legs: () the last plan's legs (0: no path; :attr:`LegPlan.legs`).
      via: (4,) a car's last via pose ``x, y, yaw, on`` (:meth:`rmpc_jax.rmp.Via.scene_via`);
        off (:data:`rmpc_jax.rmp.via.NO_VIA`) for a robot without the pose approach.
      anchor: (2,) where the target was when it last moved (the stall count's).
      still: () control steps since then with the robot near it.
      pushed: () whether the target has moved since the episode began.
      dropped: () whether the plan is dropped for the rest of the episode (:data:`PATIENCE`).
    """

    inner: Any
    first: jax.Array
    legs: jax.Array
    via: jax.Array
    anchor: jax.Array
    still: jax.Array
    pushed: jax.Array
    dropped: jax.Array

    @property
    def params(self):
        """The wrapped planner's scene params."""
        return self.inner.params

    @property
    def nan_count(self) -> jax.Array:
        """The wrapped planner's look-ahead NaN count (0 if it keeps none)."""
        return getattr(self.inner, "nan_count", jnp.int32(0))

    @property
    def tied_count(self) -> jax.Array:
        """The wrapped planner's count of steps with all look-ahead returns tied (0 if none)."""
        return getattr(self.inner, "tied_count", jnp.int32(0))


def scene_plan(spec: Spec, arrays, qpos: jax.Array, prev: jax.Array | int = -2) -> LegPlan:
    """:func:`plan_legs` for an observed joint state of a scene of ``spec``'s template."""
    objs = qpos[spec.oq()]  # (N, 3)
    half = None if spec.robot.FIXED_FACES else arrays.robot_half  # a car lines up with the leg
    return plan_legs(objs[0, :2], arrays.radii[0], objs[1:, :2], arrays.radii[1:], arrays.goal,
                     arrays.robot_radius, prev, robot_half=half)  # fmt: skip


def with_push_plan(planner: Planner, reposition: bool = False) -> Planner:
    """``planner`` run toward the sub-goal of a push plan made at every step (module docstring).

    With ``reposition`` a car (``spec.pose_approach``) also gets a via pose every step
    (:func:`rmpc_jax.rmp.via.choose_via`, the default weights as the robot drives them), in
    the scene its planner sees (``SceneArrays.via``): where the direct approach to its
    pre-push pose collides, it drives round through the via; where that approach reverses,
    it holds the first move to its cusp. Scenes of one object (no
    obstacle) are planned for as they are: the wrapper returns ``planner`` itself.
    """
    spec = planner.spec
    if spec.num_objects < 2:
        return planner
    if not isinstance(reposition, bool):
        raise ValueError(f"reposition: must be True or False, got {reposition!r}")
    via_on = reposition and spec.pose_approach
    patient = not spec.pose_approach  # a car keeps its plan (module docstring)

    def init(key, params=None) -> PlannedState:
        inner = planner.init(key) if params is None else planner.init(key, params)
        anchor = jnp.full(2, jnp.inf, jnp.float32)  # the first observation sets it
        return PlannedState(inner, jnp.int32(-2), jnp.int32(1), jnp.asarray(NO_VIA, jnp.float32),
                            anchor, jnp.int32(0), jnp.bool_(False), jnp.bool_(False))  # fmt: skip

    def step(state: PlannedState, obs):
        params = state.inner.params
        anchor, still = stall_count(spec, obs, state.anchor, state.still)
        moved = jnp.any(anchor != state.anchor) & jnp.all(jnp.isfinite(state.anchor))
        pushed = state.pushed | moved
        dropped = state.dropped | (patient & pushed & (still >= PATIENCE))
        plan = scene_plan(spec, params.arrays, obs.qpos, state.first)
        arrays = dataclasses.replace(params.arrays, goal=jnp.where(dropped, params.arrays.goal, plan.aim))
        via = state.via
        if via_on:
            robot, scene = rmp_inputs(spec, arrays, obs.qpos, obs.qvel)
            chosen = rmp.choose_via(robot, scene, field_weights(spec, rmp.default_weights()), via)
            via = chosen.scene_via()
            arrays = dataclasses.replace(arrays, via=via)
        inner = dataclasses.replace(state.inner, params=dataclasses.replace(params, arrays=arrays))
        action, inner = planner.step(inner, obs)
        inner = dataclasses.replace(inner, params=params)  # the true goal stays in the state
        return action, PlannedState(inner, plan.first, plan.legs, via, anchor, still, pushed, dropped)

    return Planner(init, step, spec, planner.observes)


def plan_numpy(target, target_radius, centres, radii, goal, robot_radius, margin=MARGIN,
               robot_half=None):  # fmt: skip
    """:func:`plan_legs` without its hold, as a NumPy reference for the tests: brute force."""
    target, goal = np.asarray(target, float), np.asarray(goal, float)
    centres, radii = np.asarray(centres, float), np.asarray(radii, float)
    inflated = radii + target_radius + margin
    reach = robot_radius if robot_half is None else robot_half[0]
    standoff = target_radius + reach + STANDOFF
    w = np.asarray(waypoints(jnp.asarray(centres, jnp.float32), jnp.asarray(inflated, jnp.float32)))
    here = np.linalg.norm(target - centres, axis=-1)

    def posed_clear(pre, u, c, r):
        if robot_half is None:
            return np.linalg.norm(pre - c) - robot_radius >= r
        rot = np.array([[u[0], u[1]], [-u[1], u[0]]])  # world -> the robot's (along, across)
        local = np.abs(rot @ (c - pre)) - np.asarray(robot_half, float)
        return np.linalg.norm(np.maximum(local, 0.0)) >= r

    def ok(a, b, gap):
        for c, need, r in zip(centres, np.minimum(inflated, gap), radii):
            ab = b - a
            t = np.clip(np.dot(c - a, ab) / max(np.dot(ab, ab), 1e-12), 0, 1)
            if np.linalg.norm(a + t * ab - c) < need - 1e-6:
                return False
            u = ab / max(np.linalg.norm(ab), 1e-9)
            if not posed_clear(a - standoff * u, u, c, r):
                return False
        return True

    best = (np.inf, None)
    paths = [[]] + [[i] for i in range(len(w))] + [[i, k] for i in range(len(w)) for k in range(len(w))]
    for path in paths:
        points = [target, *(w[i] for i in path), goal]
        gaps = [here] + [inflated] * len(path)
        if all(ok(points[j], points[j + 1], gaps[j]) for j in range(len(points) - 1)):
            cost = sum(np.linalg.norm(points[j + 1] - points[j]) for j in range(len(points) - 1))
            cost += LEG_COST * len(path)
            if cost < best[0]:
                best = (cost, path)
    return best
