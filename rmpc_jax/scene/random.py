"""Random valid scenes, deterministic per seed, and the seed policy.

Development and tuning use ``DEV_SEEDS = [0, HELDOUT_SEED_START)``; the held-out
evaluation uses ``HELDOUT_SEEDS``, ``HELDOUT_SEED_START + i`` for ``i`` in ``[0, 500)``.
"""

from __future__ import annotations

import numpy as np

from rmpc_jax import library
from rmpc_jax.robots import get_robot
from rmpc_jax.scene.geometry import box_polygon, inside, overlap, polygon
from rmpc_jax.scene.schema import Goal, Object, Robot, Scene, Workspace

HELDOUT_SEED_START = 1_000_000
DEV_SEEDS = range(0, HELDOUT_SEED_START)
HELDOUT_SEEDS = range(HELDOUT_SEED_START, HELDOUT_SEED_START + 500)


def random_scene(
    seed: int,
    num_objects: int = 5,
    robot: str = "pusher",
    workspace: Workspace = Workspace((-0.6, 0.6), (-0.45, 0.45)),
    clutter_on_path: float = 0.5,
) -> Scene:
    """A random valid scene, deterministic per ``seed``.

    Objects are drawn from the library without overlap. Object 0 is the target; the goal
    lies 0.3-0.55 m from it, inside the workspace, with room around it for the target and
    room behind the target for the robot to push. With probability ``clutter_on_path`` one
    obstacle is placed near the straight target-goal line (the interesting case).

    Args:
      seed: development seeds are below ``HELDOUT_SEED_START``; held-out evaluation uses
        ``HELDOUT_SEEDS``.
      num_objects: N >= 1, including the target.
      robot: robot kind.
      workspace: table area.
      clutter_on_path: probability of an obstacle near the target-goal line.
    """
    if num_objects < 1:
        raise ValueError(f"num_objects: must be >= 1, got {num_objects}")
    rng = np.random.default_rng(seed)
    names = list(library.LIBRARY)
    rk = get_robot(robot)
    rp = rk.Params()
    for _ in range(1000):
        scene = _try_random_scene(rng, names, num_objects, robot, rk, rp, workspace, clutter_on_path)
        if scene is not None:
            return scene
    raise RuntimeError(f"random_scene: no valid scene found for seed {seed}")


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
    dist = rng.uniform(0.3, 0.55)
    ang = rng.uniform(-np.pi, np.pi)
    gx, gy = tx + dist * np.cos(ang), ty + dist * np.sin(ang)
    r_t = target.footprint.radius
    if not (ws.x[0] + m + r_t <= gx <= ws.x[1] - m - r_t and ws.y[0] + m + r_t <= gy <= ws.y[1] - m - r_t):
        return None
    goal_dir = np.array([np.cos(ang), np.sin(ang)])
    push_pos = np.array([tx, ty]) - goal_dir * (r_t + rk.radius(rp) + 0.02)

    # Obstacles: the first one optionally near the straight path, the rest anywhere.
    on_path = rng.uniform() < clutter_on_path
    tries = 0
    while len(objs) < n and tries < 200:
        tries += 1
        cat = names[rng.integers(len(names))]
        if on_path and len(objs) == 1:
            s = rng.uniform(0.4, 0.8)
            off = rng.normal(0, 0.04)
            p = np.array([tx, ty]) + s * dist * goal_dir + off * np.array([-goal_dir[1], goal_dir[0]])
        else:
            p = np.array([rng.uniform(*ws.x), rng.uniform(*ws.y)])
        o = Object(cat, float(p[0]), float(p[1]), float(rng.uniform(-np.pi, np.pi)))
        fp = o.footprint
        # Keep the goal region and the initial push position clear.
        if np.hypot(p[0] - gx, p[1] - gy) < r_t + fp.radius + 0.03:
            continue
        if np.linalg.norm(p - push_pos) < rk.radius(rp) + fp.radius + 0.02:
            continue
        if not free(o, 0.01):
            continue
        objs.append(o)
        polys.append(polygon(o.x, o.y, o.yaw, fp))
    if len(objs) < n:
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
