"""Planar pose of a classified segment by fitting the library model to its points.

Every library shape is convex, so its signed distance inside and near its surface is the
largest signed distance to the planes of its faces: ``sdf(q) = max_f (n_f . q - d_f)``.
The fit moves the model over the table, keeping its resting height, to put every visible
point on its surface: a robust (Cauchy) Gauss-Newton/Levenberg-Marquardt problem in the
three planar degrees of freedom ``(x, y, yaw)``. This is point-to-plane ICP with the
closest face found analytically, so no mesh query is needed, and it vectorises: the
segments and yaw hypotheses of a cloud are fitted together with ``vmap``.

The principal-axis yaw of a segment is only known up to quarter turns (which side is
long depends on the category and rest), so the fit screens four hypotheses
``yaw0 + k pi / 2`` with a few iterations each and refines the cheapest.

Measured on 60 held-out scenes: 2 screening + 6 refining iterations on 128 points give
the same median errors as 3 + 9 (0.5 mm, 0.3 deg) at two thirds of the time; 256 points
(with 3 + 9) cost 2.6x as much for a p90 position error of 2.2 instead of 2.7 mm.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from rmpc_jax import library
from rmpc_jax.perception import synth

NUM_HYPOTHESES = 4
FIT_POINTS = 128  # of a segment's samples (see the module docstring)
ITERATIONS = 8
SCREEN_ITERATIONS = 2
ROBUST_SCALE = 0.005  # m, Cauchy scale of the point residuals
MAX_STEP = (0.02, 0.02, 0.25)  # per-iteration step bound on (x, y, yaw)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ShapeTable:
    """Face planes of every (category, rest) model, C categories, F planes each.

    Attributes:
      planes: (C, 2, F, 4) ``(n, d)`` of each face in the rested body frame (z up, origin
        at the body centre): a point ``q`` is inside when ``n . q <= d`` for every face.
        Shapes with fewer faces repeat their first plane.
      centre_height: (C, 2) height of the body centre above the table.
      half: (C, 2, 2) footprint half extents.
    """

    planes: jax.Array
    centre_height: jax.Array
    half: jax.Array


def _hull_planes(vertices: np.ndarray) -> np.ndarray:
    import trimesh

    hull = trimesh.convex.convex_hull(vertices)
    n = np.asarray(hull.face_normals)
    d = np.einsum("fj,fj->f", n, np.asarray(hull.triangles)[:, 0])
    planes = np.unique(np.round(np.c_[n, d], 9), axis=0)
    return planes


@functools.lru_cache(maxsize=1)
def shape_table() -> ShapeTable:
    """The :class:`ShapeTable` of :data:`synth.CATEGORIES` (computed once, on the host)."""
    rows, heights, halves = [], [], []
    for name in synth.CATEGORIES:
        c = library.LIBRARY[name]
        if c.shape == "box":
            signs = np.array([[a, b, e] for a in (-1, 1) for b in (-1, 1) for e in (-1, 1)])
            verts = signs * np.array(c.dims) / 2
        else:
            verts = library.mesh_vertices(name)
        per_rest, h, hh = [], [], []
        for rest in library.RESTS:
            per_rest.append(_hull_planes(verts @ synth.rest_rotation(rest).T))
            fp = library.footprint(c.shape, c.dims, rest)
            h.append(fp.height / 2)
            hh.append(fp.half)
        rows.append(per_rest)
        heights.append(h)
        halves.append(hh)
    f = max(len(p) for per in rows for p in per)
    planes = np.stack(
        [np.stack([np.concatenate([p, np.repeat(p[:1], f - len(p), 0)]) for p in per]) for per in rows]
    )
    return ShapeTable(
        jnp.asarray(planes, jnp.float32),
        jnp.asarray(heights, jnp.float32),
        jnp.asarray(halves, jnp.float32),
    )


def _local(pose: jax.Array, points: jax.Array, height: jax.Array) -> jax.Array:
    """Table-frame points (M, 3) in the rested body frame of a model at ``pose`` (3,)."""
    c, s = jnp.cos(pose[2]), jnp.sin(pose[2])
    dx = points[:, 0] - pose[0]
    dy = points[:, 1] - pose[1]
    return jnp.stack([c * dx + s * dy, -s * dx + c * dy, points[:, 2] - height], axis=1)


def residuals(pose: jax.Array, points: jax.Array, planes: jax.Array, height: jax.Array) -> jax.Array:
    """Signed distances (M,) of table-frame points (M, 3) to a model at ``pose`` (3,).

    Args:
      pose: ``(x, y, yaw)`` of the body centre.
      points: (M, 3) points in the table frame.
      planes: (F, 4) face planes of the rested model.
      height: () body-centre height above the table.
    """
    q = _local(pose, points, height)
    sd = (q[:, 0:1] * planes[None, :, 0] + q[:, 1:2] * planes[None, :, 1]
          + q[:, 2:3] * planes[None, :, 2] - planes[None, :, 3])
    return jnp.max(sd, axis=1)


def _residuals_and_jacobian(pose, points, planes, height):
    """Residuals (M,) and their analytic Jacobian (M, 3) w.r.t. ``(x, y, yaw)``.

    The residual is the active face's ``n . q - d`` with ``q = Rz(-yaw) (p - t)``, so
    ``dq/dx = (-c, s, 0)``, ``dq/dy = (-s, -c, 0)`` and ``dq/dyaw = (q_y, -q_x, 0)``.
    Written elementwise: XLA's CPU dot with an inner size of 3, and gathers, are slower.
    """
    q = _local(pose, points, height)
    nx, ny, nz, d = planes[:, 0], planes[:, 1], planes[:, 2], planes[:, 3]
    sd = q[:, 0:1] * nx[None] + q[:, 1:2] * ny[None] + q[:, 2:3] * nz[None] - d[None]  # (M, F)
    r = jnp.max(sd, axis=1)
    active = sd >= r[:, None]
    count = jnp.sum(active, axis=1)
    ax = jnp.sum(jnp.where(active, nx[None], 0.0), axis=1) / count
    ay = jnp.sum(jnp.where(active, ny[None], 0.0), axis=1) / count
    c, s = jnp.cos(pose[2]), jnp.sin(pose[2])
    jac = jnp.stack([-ax * c + ay * s, -ax * s - ay * c, ax * q[:, 1] - ay * q[:, 0]], axis=1)
    return r, jac


def _solve3(a: jax.Array, b: jax.Array) -> jax.Array:
    """Solve a symmetric positive definite 3x3 system ``a x = b`` by the adjugate.

    A LAPACK call costs more than the arithmetic at this size on CPU.
    """
    c00 = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
    c01 = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
    c02 = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
    c11 = a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0]
    c12 = a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1]
    c22 = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
    adj = jnp.array([[c00, c01, c02], [c01, c11, c12], [c02, c12, c22]])
    det = a[0, 0] * c00 + a[0, 1] * c01 + a[0, 2] * c02
    return adj @ b / det


def robust_cost(r: jax.Array) -> jax.Array:
    """Mean Cauchy loss of residuals (M,) at scale ``ROBUST_SCALE``."""
    k = ROBUST_SCALE
    return jnp.mean(k * k * jnp.log1p((r / k) ** 2))


def fit_pose(
    points: jax.Array,
    planes: jax.Array,
    height: jax.Array,
    pose0: jax.Array,
    iterations: int = ITERATIONS,
) -> tuple[jax.Array, jax.Array]:
    """Fit one model to one segment from one initial pose.

    Args:
      points: (M, 3) segment points in the table frame.
      planes: (F, 4) face planes of the model.
      height: () body-centre height above the table.
      pose0: (3,) initial ``(x, y, yaw)``.
      iterations: Levenberg-Marquardt iterations (static).

    Returns:
      The fitted pose (3,) and its robust cost ().
    """
    step_max = jnp.asarray(MAX_STEP, jnp.float32)

    def body(_, pose):
        r, j = _residuals_and_jacobian(pose, points, planes, height)
        w = 1.0 / (1.0 + (r / ROBUST_SCALE) ** 2)  # IRLS weights of the Cauchy loss
        jw = j * w[:, None]
        a = jnp.sum(jw[:, :, None] * j[:, None, :], axis=0)
        a = a + 1e-3 * jnp.diag(jnp.diag(a)) + 1e-9 * jnp.eye(3)
        delta = -_solve3(a, jnp.sum(jw * r[:, None], axis=0))
        return pose + jnp.clip(delta, -step_max, step_max)

    pose = jax.lax.fori_loop(0, iterations, body, pose0)
    return pose, robust_cost(residuals(pose, points, planes, height))


def fit_segment(
    points: jax.Array, planes: jax.Array, height: jax.Array, centre: jax.Array, yaw0: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """Fit from the four quarter-turn yaw hypotheses and refine the best.

    Every hypothesis gets ``SCREEN_ITERATIONS``; the cheapest then gets the remaining
    ``ITERATIONS - SCREEN_ITERATIONS`` (a quarter of the work of refining all four).

    Args:
      points: (M, 3) table-frame points.
      planes: (F, 4) model planes.
      height: () body-centre height.
      centre: (2,) initial centre.
      yaw0: () principal-axis yaw.

    Returns:
      pose (3,) with yaw wrapped to (-pi, pi], and cost ().
    """
    yaws = yaw0 + jnp.pi / 2 * jnp.arange(NUM_HYPOTHESES, dtype=jnp.float32)
    pose0 = jnp.concatenate(
        [jnp.broadcast_to(centre, (NUM_HYPOTHESES, 2)), yaws[:, None]], axis=1
    )
    screen = functools.partial(fit_pose, iterations=SCREEN_ITERATIONS)
    poses, costs = jax.vmap(screen, in_axes=(None, None, None, 0))(points, planes, height, pose0)
    pose, cost = fit_pose(points, planes, height, poses[jnp.argmin(costs)],
                          ITERATIONS - SCREEN_ITERATIONS)
    yaw = jnp.arctan2(jnp.sin(pose[2]), jnp.cos(pose[2]))
    return jnp.concatenate([pose[:2], yaw[None]]), cost
