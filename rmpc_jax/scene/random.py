"""Random valid scenes, deterministic per seed, and the seed policy.

Two scene families, each the setting of one robot:

* ``"table"`` (the pusher's): a 1.2 m x 0.9 m table (:data:`TABLE`), the robot anywhere on
  it at yaw 0, goals 0.3-0.55 m from the target;
* ``"floor"`` (a robot that turns, the RC car): a 2 m x 2 m floor (:data:`FLOOR`), sized
  from the car's turning radius, the car 0.5-1 m from the target at any heading, goals
  0.3-0.6 m away, the obstacles within 0.8 m of the target (:func:`random_scene`).

Development and tuning use ``DEV_SEEDS = [0, HELDOUT_SEED_START)``; the held-out
evaluation uses ``HELDOUT_SEEDS``, ``HELDOUT_SEED_START + i`` for ``i`` in ``[0, 500)``.
"""

from __future__ import annotations

import numpy as np

from rmpc_jax import library
from rmpc_jax.constants import HELDOUT_SEED_START
from rmpc_jax.robots import get_robot
from rmpc_jax.scene.geometry import box_polygon, inside, overlap, polygon
from rmpc_jax.scene.parts import Goal, Object, Robot, Workspace
from rmpc_jax.scene.schema import Scene

DEV_SEEDS = range(0, HELDOUT_SEED_START)
HELDOUT_SEEDS = range(HELDOUT_SEED_START, HELDOUT_SEED_START + 500)

TABLE = Workspace((-0.6, 0.6), (-0.45, 0.45))
"""The pusher's table, 1.2 m x 0.9 m (the ``"table"`` family)."""

FLOOR = Workspace((-1.0, 1.0), (-1.0, 1.0))
"""The RC car's floor, 2 m x 2 m (the ``"floor"`` family).

With the default car (turning radius 0.48 m) the target stands at least 0.64 m from the
edge, the radius swept by the car's outer front corner on a full-lock turn
(``hypot(R + width / 2, length / 2 + b)``), so that a full-lock turn round the pre-push pose,
on either side, stays on the floor: a 0.73 m x 0.73 m square for the target in the middle.
"""

FAMILIES = ("table", "floor")
TABLE_GOAL = (0.3, 0.55)  # m: target-goal distance of the "table" family

# The "floor" family (a robot that turns), in metres.
FLOOR_GOAL = (0.3, 0.6)  # target-goal distance
FLOOR_START = (0.5, 1.0)  # robot centre to target centre at the start
FLOOR_CLUTTER = 0.8  # obstacles (other than the one on the path) lie within this of the target
FLOOR_GAP = 0.05  # least gap between objects, and between the robot and any object
FLOOR_LANE = 0.2  # kept clear behind the car's footprint lined up in contact behind the target



def obstacle_candidate(rng: np.random.Generator, names, on_path: bool, target_xy, dist: float,
                       goal_dir: np.ndarray, draw_free) -> tuple[Object, np.ndarray]:  # fmt: skip
    """One obstacle draw of a random scene: its category, position and yaw, in this order.

    ``on_path``: 0.4–0.8 of the way from the target to the goal (``dist`` along
    ``goal_dir``), N(0, 4 cm) across; otherwise the position ``draw_free()`` returns.

    Returns:
      ``(Object, p (2,))``.
    """
    cat = names[rng.integers(len(names))]
    if on_path:
        s = rng.uniform(0.4, 0.8)
        off = rng.normal(0, 0.04)
        p = np.asarray(target_xy) + s * dist * goal_dir + off * np.array([-goal_dir[1], goal_dir[0]])
    else:
        p = draw_free()
    return Object(cat, float(p[0]), float(p[1]), float(rng.uniform(-np.pi, np.pi))), p


def place_obstacles(rng: np.random.Generator, names, n: int, objs: list, polys: list, target_xy,
                    goal, clutter_on_path: float, draw_free, accept, tries: int = 200) -> bool:  # fmt: skip
    """Draw obstacles into ``objs``/``polys`` until the scene has ``n`` objects or ``tries`` ran out.

    First one draw of whether the first obstacle lies near the straight target-goal path
    (probability ``clutter_on_path``), then :func:`obstacle_candidate` draws, each kept when
    it keeps the goal region clear (its bounding circle 3 cm from the target's round the
    goal) and ``accept(obstacle, p)`` returns its footprint polygon (None: rejected).

    Args:
      rng: the scene's generator.
      names: the categories to draw from.
      n: objects the scene needs, the target included.
      objs: the scene's objects so far, the target first; appended to.
      polys: their footprint polygons; appended to.
      target_xy: the target's position.
      goal: ``(gx, gy, distance, angle, unit direction)`` of :func:`goal_around`.
      clutter_on_path: probability that the first obstacle lies near the path.
      draw_free: the position of an obstacle off the path (2,).
      accept: ``(obstacle, p) -> polygon or None``, the family's own checks.
      tries: candidates drawn at most.

    Returns:
      Whether the scene has its ``n`` objects.
    """
    gx, gy, dist, _, goal_dir = goal
    r_t = objs[0].footprint.radius
    on_path = rng.uniform() < clutter_on_path
    for _ in range(tries):
        if len(objs) >= n:
            break
        o, p = obstacle_candidate(rng, names, on_path and len(objs) == 1, target_xy, dist,
                                  goal_dir, draw_free)  # fmt: skip
        if np.hypot(p[0] - gx, p[1] - gy) < r_t + o.footprint.radius + 0.03:  # the goal region
            continue
        poly = accept(o, p)
        if poly is not None:
            objs.append(o)
            polys.append(poly)
    return len(objs) >= n


def near_target(rng: np.random.Generator, tx: float, ty: float) -> np.ndarray:
    """A point uniform over the disc of radius :data:`FLOOR_CLUTTER` round the target (2,)."""
    r, a = FLOOR_CLUTTER * np.sqrt(rng.uniform()), rng.uniform(-np.pi, np.pi)
    return np.array([tx + r * np.cos(a), ty + r * np.sin(a)])

def random_scene(
    seed: int,
    num_objects: int = 5,
    robot: str = "pusher",
    workspace: Workspace | None = None,
    clutter_on_path: float = 0.5,
    family: str | None = None,
) -> Scene:
    """A random valid scene, deterministic per ``seed``.

    Objects are drawn from the library without overlap. Object 0 is the target. With
    probability ``clutter_on_path`` one obstacle is placed near the straight target-goal line
    (the interesting case), 0.4-0.8 of the way to the goal and N(0, 4 cm) across it.

    ``"table"`` (the pusher's family; :data:`TABLE`): the goal lies 0.3-0.55 m from the
    target, inside the workspace, with room around it for the target and room behind the
    target for the robot to push; the robot stands anywhere free, at yaw 0, at least
    0.15 m from the target.

    ``"floor"`` (a robot that turns, e.g. the RC car; :data:`FLOOR`): the target stands at
    least the car's full-lock swept radius from the edge (:data:`FLOOR`); the goal lies
    0.3-0.6 m from it (:data:`FLOOR_GOAL`); the lane behind the target is kept clear: the
    car's footprint lined up in contact behind the target, toward the goal, and
    :data:`FLOOR_LANE` behind it, with :data:`FLOOR_GAP` to spare on every side; the other
    obstacles lie within :data:`FLOOR_CLUTTER` of the target; objects keep
    :data:`FLOOR_GAP` apart; the car starts 0.5-1.0 m from the target
    (:data:`FLOOR_START`), at a uniformly random heading, :data:`FLOOR_GAP` clear of every
    object.

    Args:
      seed: development seeds are below ``HELDOUT_SEED_START``; held-out evaluation uses
        ``HELDOUT_SEEDS``.
      num_objects: N >= 1, including the target.
      robot: robot kind.
      workspace: the area scenes are drawn in; default: the family's (:data:`TABLE`,
        :data:`FLOOR`).
      clutter_on_path: probability of an obstacle near the target-goal line.
      family: ``"table"`` or ``"floor"``; default: ``"floor"`` for a robot that turns
        (``RobotKind.turning``), else ``"table"``.

    Raises:
      ValueError: for ``num_objects < 1``, an unknown family, or a floor too small for the
        car to turn round the target.
    """
    if num_objects < 1:
        raise ValueError(f"num_objects: must be >= 1, got {num_objects}")
    rk = get_robot(robot)
    rp = rk.Params()
    if family is None:
        family = "table" if rk.turning(rp) is None else "floor"
    if family not in FAMILIES:
        raise ValueError(f"family: unknown {family!r}; known: {', '.join(FAMILIES)}")
    if family == "floor" and rk.turning(rp) is None:
        raise ValueError(f"family: 'floor' is for a robot that turns, not {robot!r}")
    if workspace is None:
        workspace = TABLE if family == "table" else FLOOR
    rng = np.random.default_rng(seed)
    names = list(library.LIBRARY)
    draw = _try_random_scene if family == "table" else _try_floor_scene
    for _ in range(1000):
        scene = draw(rng, names, num_objects, robot, rk, rp, workspace, clutter_on_path)
        if scene is not None:
            return scene
    raise RuntimeError(f"random_scene: no valid scene found for seed {seed}")


def goal_around(rng, ws, margin: float, tx: float, ty: float, r_t: float, dist_range):
    """A goal at a random distance (in ``dist_range``) and direction from the target at ``(tx, ty)``.

    Draws the distance, then the direction; the goal must keep the target's bounding
    radius ``r_t`` plus ``margin`` inside the workspace ``ws``.

    Returns:
      ``(gx, gy, distance, angle, unit direction (2,))``, or None where the goal falls
      too near an edge.
    """
    dist = rng.uniform(*dist_range)
    ang = rng.uniform(-np.pi, np.pi)
    gx, gy = tx + dist * np.cos(ang), ty + dist * np.sin(ang)
    lo_x, hi_x = ws.x[0] + margin + r_t, ws.x[1] - margin - r_t
    lo_y, hi_y = ws.y[0] + margin + r_t, ws.y[1] - margin - r_t
    if not (lo_x <= gx <= hi_x and lo_y <= gy <= hi_y):
        return None
    return gx, gy, dist, ang, np.array([np.cos(ang), np.sin(ang)])


def _try_random_scene(rng, names, n, robot, rk, rp, ws, clutter_on_path):
    m = 0.08  # margin to the workspace edge
    objs: list[Object] = []
    polys: list[np.ndarray] = []

    def free(o: Object, gap: float) -> bool:
        poly = polygon(o.x, o.y, o.yaw, o.footprint)
        return inside(poly, ws) and not any(overlap(poly, p, gap) for p in polys)

    # Target and goal.
    cat = names[rng.integers(len(names))]
    tx = rng.uniform(ws.x[0] + 0.3, ws.x[1] - 0.3)
    ty = rng.uniform(ws.y[0] + 0.2, ws.y[1] - 0.2)
    target = Object(cat, float(tx), float(ty), float(rng.uniform(-np.pi, np.pi)))
    if not free(target, 0.0):
        return None
    objs.append(target)
    polys.append(polygon(target.x, target.y, target.yaw, target.footprint))
    r_t = target.footprint.radius
    goal = goal_around(rng, ws, m, tx, ty, r_t, TABLE_GOAL)
    if goal is None:
        return None
    gx, gy, dist, ang, goal_dir = goal
    push_pos = np.array([tx, ty]) - goal_dir * (r_t + rk.radius(rp) + 0.02)

    # Obstacles: the first one optionally near the straight path, the rest anywhere,
    # clear of the initial push position.
    def accept(o: Object, p: np.ndarray) -> np.ndarray | None:
        fp = o.footprint
        if np.linalg.norm(p - push_pos) < rk.radius(rp) + fp.radius + 0.02 or not free(o, 0.01):
            return None
        return polygon(o.x, o.y, o.yaw, fp)

    def anywhere() -> np.ndarray:
        return np.array([rng.uniform(*ws.x), rng.uniform(*ws.y)])

    if not place_obstacles(rng, names, n, objs, polys, (tx, ty), goal, clutter_on_path, anywhere, accept):
        return None

    # Robot: anywhere free, at least 0.15 m from the target.
    hx, hy = rk.half_extents(rp)
    for _ in range(100):
        rx = rng.uniform(ws.x[0] + m, ws.x[1] - m)
        ry = rng.uniform(ws.y[0] + m, ws.y[1] - m)
        if np.hypot(rx - tx, ry - ty) < 0.15 + r_t:
            continue
        rpoly = box_polygon(rx, ry, 0.0, (hx, hy))
        if inside(rpoly, ws) and not any(overlap(rpoly, p, 0.02) for p in polys):
            break
    else:
        return None
    scene = Scene(
        ws,
        Robot(robot, float(rx), float(ry), 0.0),
        tuple(objs),
        0,
        Goal(float(gx), float(gy), 0.05),
    )
    scene.validate()
    return scene


def _floor_room(rk, rp) -> float:
    """Distance the target keeps to the floor's edge: the car's full-lock swept radius (m)."""
    turn_radius, axle = rk.turning(rp)
    hx, hy = rk.half_extents(rp)
    return float(np.hypot(turn_radius + hy, hx + axle))


def _try_floor_scene(rng, names, n, robot, rk, rp, ws, clutter_on_path):
    m = 0.08  # margin of the goal to the workspace edge
    room = _floor_room(rk, rp)
    if ws.x[1] - ws.x[0] <= 2 * room or ws.y[1] - ws.y[0] <= 2 * room:
        raise ValueError(
            f"workspace: a floor for {robot!r} needs more than {2 * room:.2f} m on each side "
            f"(twice its full-lock swept radius), got {ws}"
        )
    hx, hy = rk.half_extents(rp)
    objs: list[Object] = []
    polys: list[np.ndarray] = []

    def free(poly: np.ndarray, gap: float) -> bool:
        return inside(poly, ws) and not any(overlap(poly, p, gap) for p in polys)

    # Target and goal.
    cat = names[rng.integers(len(names))]
    tx = rng.uniform(ws.x[0] + room, ws.x[1] - room)
    ty = rng.uniform(ws.y[0] + room, ws.y[1] - room)
    target = Object(cat, float(tx), float(ty), float(rng.uniform(-np.pi, np.pi)))
    tpoly = polygon(target.x, target.y, target.yaw, target.footprint)
    objs.append(target)
    polys.append(tpoly)
    r_t = target.footprint.radius
    goal = goal_around(rng, ws, m, tx, ty, r_t, FLOOR_GOAL)
    if goal is None:
        return None
    gx, gy, dist, ang, goal_dir = goal
    # The lane: the car lined up in contact behind the target (bounding radius), and
    # FLOOR_LANE behind it.
    lane_c = np.array([tx, ty]) - goal_dir * (r_t + hx + FLOOR_LANE / 2)
    lane = box_polygon(lane_c[0], lane_c[1], ang, (hx + FLOOR_LANE / 2, hy))

    # Obstacles: the first one optionally near the straight path, the rest near the target,
    # clear of the lane.
    def accept(o: Object, p: np.ndarray) -> np.ndarray | None:
        poly = polygon(o.x, o.y, o.yaw, o.footprint)
        return None if overlap(poly, lane, FLOOR_GAP) or not free(poly, FLOOR_GAP) else poly

    def near() -> np.ndarray:
        return near_target(rng, tx, ty)

    if not place_obstacles(rng, names, n, objs, polys, (tx, ty), goal, clutter_on_path, near, accept):
        return None

    # Robot: FLOOR_START from the target, any heading, clear of every object.
    for _ in range(100):
        r, a = rng.uniform(*FLOOR_START), rng.uniform(-np.pi, np.pi)
        rx, ry, ryaw = tx + r * np.cos(a), ty + r * np.sin(a), rng.uniform(-np.pi, np.pi)
        if free(box_polygon(rx, ry, ryaw, (hx, hy)), FLOOR_GAP):
            break
    else:
        return None
    scene = Scene(
        ws,
        Robot(robot, float(rx), float(ry), float(ryaw)),
        tuple(objs),
        0,
        Goal(float(gx), float(gy), 0.05),
    )
    scene.validate()
    return scene
