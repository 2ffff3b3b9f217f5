"""Planar footprint polygons and the overlap and containment tests behind scene validity.

Host-side NumPy helpers used by validation, random scenes and perception. A polygon is a
(P, 2) array of convex vertices in the table frame.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from rmpc_jax import library

if TYPE_CHECKING:
    from rmpc_jax.scene.parts import Workspace
    from rmpc_jax.scene.schema import Scene

OVERLAP_MARGIN = 0.0  # objects may touch but not interpenetrate in a valid scene


def box_polygon(x, y, yaw, half) -> np.ndarray:
    """Rectangle with half extents ``half = (hx, hy)`` at pose ``(x, y, yaw)``, (4, 2)."""
    hx, hy = half
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
    return local @ np.array([[c, s], [-s, c]]) + np.array([x, y])


def polygon(x, y, yaw, fp: library.Footprint) -> np.ndarray:
    """Footprint as a convex polygon (discs as circumscribed 16-gons), (P, 2)."""
    if fp.kind == "box":
        return box_polygon(x, y, yaw, fp.half)
    r = fp.half[0] / math.cos(math.pi / 16)
    ang = 2 * np.pi * np.arange(16) / 16
    return np.stack([x + r * np.cos(ang), y + r * np.sin(ang)], axis=1)


def overlap(a: np.ndarray, b: np.ndarray, margin: float) -> bool:
    """Whether convex polygons ``a`` and ``b`` are not separated by more than ``margin``.

    A separating-axis test, shrunk by a 1e-6 tolerance so that polygons may touch.

    Args:
      a: (P, 2) convex polygon.
      b: (Q, 2) convex polygon.
      margin: the gap (m) below which the two count as overlapping; 0 allows touching.
    """
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        pa, pb = a @ normals.T, b @ normals.T
        gap = np.maximum(pb.min(0) - pa.max(0), pa.min(0) - pb.max(0))
        if np.any(gap > margin - 1e-6):
            return False
    return True


def inside(poly: np.ndarray, ws: Workspace) -> bool:
    """Whether every vertex of ``poly`` lies in the workspace (boundary included)."""
    return bool(
        np.all(poly[:, 0] >= ws.x[0])
        and np.all(poly[:, 0] <= ws.x[1])
        and np.all(poly[:, 1] >= ws.y[0])
        and np.all(poly[:, 1] <= ws.y[1])
    )


def straight_push_blocked(scene: Scene) -> bool:
    """Whether an obstacle overlaps the target's straight sweep to the goal.

    The sweep is the convex hull of the target's footprint at its pose and translated to
    the goal (the area a straight push covers). This splits scenes into the two strata of
    the push-plan studies (docs/results.md): "clear" and "obstacle".
    """
    t = scene.objects[scene.target]
    start = polygon(t.x, t.y, t.yaw, t.footprint)
    sweep = np.concatenate([start, start + np.array([scene.goal.x - t.x, scene.goal.y - t.y])])
    sweep = hull(sweep)
    return any(overlap(sweep, polygon(o.x, o.y, o.yaw, o.footprint), 0.0)
               for i, o in enumerate(scene.objects) if i != scene.target)  # fmt: skip


def hull(points: np.ndarray) -> np.ndarray:
    """The convex hull of (P, 2) points, counter-clockwise (SciPy's Qhull)."""
    from scipy.spatial import ConvexHull

    return points[ConvexHull(points).vertices]
