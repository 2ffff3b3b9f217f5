"""From a raw cloud to object segments: checks, RANSAC table plane, Euclidean clustering.

:func:`segment_cloud` is the host-side front half of the detector, shared by training and
inference so that the network always sees segments made the same way:

1. :func:`check_cloud` rejects malformed clouds with a ``ValueError`` naming the problem
   (empty, wrong shape, wrong units) and drops non-finite points with a warning;
2. :func:`fit_plane` finds the table: vectorised RANSAC over plane hypotheses within
   ``max_tilt_deg`` of horizontal, then a least-squares refit on the inliers;
3. points between the height band's floor and ``max_height`` above the plane are clustered
   (the floor is ``min_height``, or, given the camera that took the cloud, the larger of
   ``min_height`` and ``band_sigmas`` standard deviations of each point's height noise under
   the sensor model ``noise``: the car's floor camera sees the floor at up to ~3 m, where
   depth noise alone lifts floor returns past 8 mm), either
   by connected components of their occupancy grid on the table (``"grid"``, default:
   single-linkage clustering at the cell size, where neighbouring cells whose top heights
   differ by ``step`` or more stay apart; ~2 ms) or by DBSCAN (``"dbscan"``, sklearn, on
   a voxel-downsampled cloud; 30x slower and it merges more touching objects);
4. each cluster with at least ``min_points`` points becomes a segment: ``num_points``
   points sampled from it in the table frame, its principal-axis yaw and the centre of its
   bounding box in that frame, and its canonical copy (centred and turned to the principal
   axes, heights kept) for the network.

The table frame has its z axis along the plane normal, its x axis along the world x axis
projected onto the plane, and its origin at the world origin's projection. For a table at
z = 0 it is the world frame.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np

from rmpc_jax.perception import sensor

MAX_SPAN = 20.0  # m: a cloud wider than this is not in metres


@dataclasses.dataclass(frozen=True)
class SegmentConfig:
    """Parameters of the segmentation front end.

    Attributes:
      ransac_sample: points the RANSAC hypotheses are scored on.
      ransac_iters: plane hypotheses.
      plane_threshold: inlier distance of the table plane (m).
      max_tilt_deg: largest angle between the table normal and the world z axis.
      min_height, max_height: height band above the table kept as object points (m).
      band_sigmas: with the cloud's camera given, a point is kept only above this many
        standard deviations of its height noise under ``noise`` (and above ``min_height``);
        0 keeps the fixed band.
      noise: the sensor model that sizes the range-grown band.
      method: ``"grid"`` (occupancy connected components) or ``"dbscan"``.
      cell: grid cell / DBSCAN voxel size (m).
      min_cell_points: grid cells with fewer points are noise.
      step: largest top-height difference between joined grid cells (m).
      eps: DBSCAN neighbourhood radius (m).
      min_points: smallest segment (points).
      num_points: M, points sampled per segment.
      seed: seed of the RANSAC and sampling draws (results are deterministic per seed).
    """

    ransac_sample: int = 1024
    ransac_iters: int = 64
    plane_threshold: float = 0.008
    max_tilt_deg: float = 30.0
    min_height: float = 0.008
    max_height: float = 0.45
    band_sigmas: float = 2.5
    noise: sensor.SensorNoise = sensor.SensorNoise()
    method: str = "grid"
    cell: float = 0.008
    min_cell_points: int = 1
    step: float = 0.03
    eps: float = 0.018
    min_points: int = 25
    num_points: int = 256
    seed: int = 0

    def __post_init__(self):
        if self.method not in ("grid", "dbscan"):
            raise ValueError(f"config.method: unknown {self.method!r}; known: grid, dbscan")
        if not 0 < self.min_height < self.max_height:
            raise ValueError("config.min_height: must lie in (0, max_height)")
        if not (np.isfinite(self.band_sigmas) and self.band_sigmas >= 0):
            raise ValueError(f"config.band_sigmas: must be finite and >= 0, got {self.band_sigmas}")


@dataclasses.dataclass(frozen=True)
class Plane:
    """The table plane ``normal . p + offset = 0``, normal pointing up.

    Attributes:
      normal: (3,) unit normal.
      offset: () plane offset (m).
      inliers: () estimated points within the threshold (from the RANSAC sample).
    """

    normal: np.ndarray
    offset: float
    inliers: int

    def frame(self) -> tuple[np.ndarray, np.ndarray]:
        """``(R, origin)`` of the table frame: ``p_table = (p - origin) @ R.T``."""
        n = self.normal
        x = np.array([1.0, 0.0, 0.0]) - n[0] * n
        if np.linalg.norm(x) < 1e-6:
            x = np.array([0.0, 1.0, 0.0]) - n[1] * n
        x /= np.linalg.norm(x)
        rot = np.stack([x, np.cross(n, x), n])
        return rot, -self.offset * n


@dataclasses.dataclass(frozen=True)
class Segments:
    """The object segments of one cloud (S segments, M points each).

    Attributes:
      plane: the table plane.
      points: (S, M, 3) float32 sampled points of each segment in the table frame.
      canonical: (S, M, 3) float32 the same points centred on ``centre`` and turned by
        ``-yaw`` (heights kept): the network input.
      centre: (S, 2) bounding-box centre in the principal-axis frame, in table coordinates.
      yaw: (S,) principal-axis yaw in the table frame.
      extent: (S, 3) bounding-box size in the principal-axis frame and the top height.
      count: (S,) points in each segment.
      members: indices into the input cloud of each segment's points.
      cloud_size: () finite points in the cloud.
    """

    plane: Plane
    points: np.ndarray
    canonical: np.ndarray
    centre: np.ndarray
    yaw: np.ndarray
    extent: np.ndarray
    count: np.ndarray
    members: tuple[np.ndarray, ...]
    cloud_size: int

    def __len__(self) -> int:
        return len(self.count)


def check_cloud(points, nan_policy: str = "drop") -> np.ndarray:
    """Validate a point cloud; returns the finite points (P', 3) float32.

    Args:
      points: (P, 3) array-like in metres.
      nan_policy: ``"drop"`` (non-finite points are removed with a warning: sensors
        report missing returns as NaN) or ``"raise"``.

    Raises:
      ValueError: naming the problem (empty, wrong shape, non-finite, not in metres).
    """
    return _check(points, nan_policy)[0]


def _check(points, nan_policy: str) -> tuple[np.ndarray, np.ndarray | None]:
    """:func:`check_cloud` plus the input index of each kept point (``None``: all kept)."""
    if nan_policy not in ("drop", "raise"):
        raise ValueError(f"nan_policy: unknown {nan_policy!r}; known: drop, raise")
    try:
        pts = np.asarray(points, dtype=np.float32)
    except (TypeError, ValueError):
        raise ValueError("points: expected an (P, 3) array of numbers") from None
    if pts.ndim != 2 or pts.shape[-1] != 3:
        raise ValueError(f"points: expected an (P, 3) array, got shape {pts.shape}")
    if len(pts) == 0:
        raise ValueError("points: the point cloud is empty (0 points)")
    # A non-finite coordinate makes the row sum non-finite (~20x faster than
    # isfinite(...).all(axis=1) on a 100k-point cloud).
    finite = np.isfinite(pts[:, 0] + pts[:, 1] + pts[:, 2])
    index = None
    if not finite.all():
        bad = int(np.size(finite) - np.count_nonzero(finite))
        if nan_policy == "raise":
            first = int(np.flatnonzero(~finite)[0])
            raise ValueError(f"points[{first}]: non-finite coordinates ({bad} such points)")
        warnings.warn(f"points: dropped {bad} non-finite points of {len(pts)}", stacklevel=4)
        index = np.flatnonzero(finite)
        pts = pts[index]
        if len(pts) == 0:
            raise ValueError("points: no finite points in the cloud")
    sub = pts[:: max(1, len(pts) // 500)]
    lo, hi = np.quantile(sub, [0.01, 0.99], axis=0)
    span = float(np.max(hi - lo))
    if span > MAX_SPAN:
        raise ValueError(
            f"points: the cloud spans {span:.0f} units; recompose expects metres "
            "(millimetres? divide by 1000)"
        )
    return pts, index


def _dot3(points: np.ndarray, v) -> np.ndarray:
    """``points @ v`` for (P, 3) float32 points and a (3,) vector, as three column products.

    OpenBLAS runs a large matrix-vector product on several threads; on a small, busy CPU
    waiting for them costs ~10 ms per call on a 180k-point cloud, against ~0.3 ms here.
    """
    v = np.asarray(v, np.float32)
    return points[:, 0] * v[0] + points[:, 1] * v[1] + points[:, 2] * v[2]


def fit_plane(points: np.ndarray, config: SegmentConfig, rng: np.random.Generator) -> Plane:
    """RANSAC fit of the dominant near-horizontal plane of a cloud (P, 3).

    Raises:
      ValueError: when no plane holds enough points.
    """
    n_all = len(points)
    sub = points[rng.integers(0, n_all, min(config.ransac_sample, n_all))]
    tri = sub[rng.integers(0, len(sub), (config.ransac_iters, 3))]  # (K, 3, 3)
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(normals, axis=1)
    normals = normals / np.maximum(norm, 1e-12)[:, None]
    normals *= np.where(normals[:, 2] < 0, -1.0, 1.0)[:, None]
    ok = (norm > 1e-9) & (normals[:, 2] >= np.cos(np.deg2rad(config.max_tilt_deg)))
    offsets = -np.einsum("kj,kj->k", normals, tri[:, 0])
    dist = np.abs(sub @ normals.T.astype(np.float32) + offsets[None, :].astype(np.float32))
    score = np.where(ok, np.sum(dist < config.plane_threshold, axis=0), -1)
    best = int(np.argmax(score))
    if score[best] < max(10, 0.05 * len(sub)):
        raise ValueError(
            f"points: no table plane found (best plane within {config.max_tilt_deg:g} deg of "
            f"horizontal, z up, holds {max(score[best], 0)} of {len(sub)} sampled points)"
        )
    inl = sub[dist[:, best] < config.plane_threshold].astype(np.float64)
    centroid = inl.mean(axis=0)
    _, _, vt = np.linalg.svd(inl - centroid, full_matrices=False)
    normal = vt[2] if vt[2, 2] > 0 else -vt[2]
    offset = -float(normal @ centroid)
    return Plane(normal, offset, int(round(len(inl) * n_all / len(sub))))


def _components(n: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Connected components of an undirected graph of n nodes and edges ``(a, b)`` (E,).

    Union-find with vectorised hooking and pointer jumping: each round hooks every root
    onto the smallest root it is linked to; a few rounds suffice. For the ~1000-node
    graphs here it is ~3x faster than ``scipy.sparse.csgraph`` with its input checks.

    Returns:
      (n,) the smallest node index of each node's component.
    """
    parent = np.arange(n)
    while True:
        pa, pb = parent[a], parent[b]
        differ = pa != pb
        if not differ.any():
            return parent
        np.minimum.at(parent, np.maximum(pa[differ], pb[differ]), np.minimum(pa[differ], pb[differ]))
        while True:
            jumped = parent[parent]
            if np.array_equal(jumped, parent):
                break
            parent = jumped


def _cluster_grid(pts: np.ndarray, config: SegmentConfig) -> np.ndarray:
    """Connected components of the occupied cells of the table grid (8-neighbours).

    Two neighbouring cells join only when their top heights differ by less than
    ``config.step``: a low object touching a tall one stays a segment of its own.

    Returns:
      (Q,) component label of each point.
    """
    cell = np.floor(pts[:, :2] / config.cell).astype(np.int64)
    cell -= cell.min(axis=0) - 1  # a border of empty cells: no wrap-around below
    gx, gy = cell.max(axis=0) + 2
    flat = cell[:, 0] * gy + cell[:, 1]
    counts = np.bincount(flat, minlength=gx * gy)
    top = np.full(gx * gy, -np.inf, np.float32)
    np.maximum.at(top, flat, pts[:, 2])
    occ = np.flatnonzero(counts >= config.min_cell_points)
    node = np.full(gx * gy, -1, np.int64)
    node[occ] = np.arange(len(occ))
    rows, cols = [], []
    for off in (1, gy - 1, gy, gy + 1):  # right, and the three neighbours of the next row
        nb = occ + off
        ok = (node[nb] >= 0) & (np.abs(top[nb] - top[occ]) < config.step)
        rows.append(node[occ[ok]])
        cols.append(node[nb[ok]])
    comp = _components(len(occ), np.concatenate(rows), np.concatenate(cols))
    return np.where(node[flat] >= 0, comp[np.maximum(node[flat], 0)], -1)


def _cluster_dbscan(pts: np.ndarray, config: SegmentConfig) -> np.ndarray:
    from sklearn.cluster import DBSCAN

    vox = np.floor(pts / config.cell).astype(np.int64)
    _, first, inverse = np.unique(vox, axis=0, return_index=True, return_inverse=True)
    labels = DBSCAN(eps=config.eps, min_samples=config.min_cell_points).fit_predict(pts[first])
    return labels[inverse.reshape(-1)]


def band_floor(
    points: np.ndarray, height: np.ndarray, plane: Plane, camera: sensor.Camera | None,
    config: SegmentConfig,
) -> np.ndarray | float:
    """The lowest height above the table kept as an object point, per point (P,) or fixed.

    A depth error ``dz`` moves a point along its ray by ``dz / (u . a)`` (``u`` the unit ray,
    ``a`` the optical axis), so its height by ``dz (u . n) / (u . a) = dz (p - c) . n / z``,
    with ``z`` the point's depth and ``c`` the camera centre: the height noise of a floor
    point is ``sigma(z)`` times the camera's height over its depth.

    Args:
      points: (P, 3) world-frame points.
      height: (P,) their heights above the plane.
      plane: the table plane.
      camera: the camera that took the cloud, or ``None`` (the fixed ``min_height``).
      config: segmentation parameters.
    """
    if camera is None or config.band_sigmas == 0:
        return config.min_height
    axis = camera.rotation[:, 2]
    depth = _dot3(points, axis) - np.float32(axis @ camera.position)
    rise = height - np.float32(plane.normal @ camera.position + plane.offset)  # (p - c) . n
    sigma = config.noise.depth_sigma(depth) * np.abs(rise) / np.maximum(depth, np.float32(1e-3))
    return np.maximum(np.float32(config.min_height), np.float32(config.band_sigmas) * sigma)


def segment_cloud(
    points, config: SegmentConfig = SegmentConfig(), nan_policy: str = "drop",
    camera: sensor.Camera | None = None,
) -> Segments:
    """Check a world-frame cloud, remove the table and cut the rest into object segments.

    Args:
      points: (P, 3) world-frame points (m).
      config: segmentation parameters.
      nan_policy: see :func:`check_cloud`.
      camera: the camera that took the cloud, which sizes the range-grown height band
        (:func:`band_floor`); ``None``: the fixed ``min_height`` band.

    Returns:
      The :class:`Segments` (possibly none).
    """
    pts, index = _check(points, nan_policy)
    rng = np.random.default_rng(config.seed)
    plane = fit_plane(pts, config, rng)
    rot, origin = plane.frame()
    h = _dot3(pts, plane.normal) + np.float32(plane.offset)
    keep = np.flatnonzero((h > config.min_height) & (h < config.max_height))
    if camera is not None:  # the range-grown band, on the few points above the fixed one
        keep = keep[h[keep] > band_floor(pts[keep], h[keep], plane, camera, config)]
    q = pts[keep] - origin.astype(np.float32)
    obj = np.stack([_dot3(q, r) for r in rot], axis=1)
    m = config.num_points
    empty = np.zeros((0, m, 3), np.float32)
    nothing = Segments(plane, empty, empty, np.zeros((0, 2)), np.zeros(0), np.zeros((0, 3)),
                       np.zeros(0, np.int64), (), len(pts))
    if len(obj) < config.min_points:
        return nothing
    if config.method == "grid":
        labels = _cluster_grid(obj, config)
    else:
        labels = _cluster_dbscan(obj, config)
    order = np.argsort(labels, kind="stable")
    lab_sorted = labels[order]
    uniq, start, cnt = np.unique(lab_sorted, return_index=True, return_counts=True)
    good = (uniq >= 0) & (cnt >= config.min_points)
    start, cnt = start[good], cnt[good]
    s = len(cnt)
    if s == 0:
        return nothing
    # M points per segment, drawn with replacement: (S, M) indices into `order`.
    draw = start[:, None] + np.floor(rng.random((s, m)) * cnt[:, None]).astype(np.int64)
    sampled = obj[order[draw]]  # (S, M, 3)
    xy = sampled[..., :2].astype(np.float64)
    mean = xy.mean(axis=1)
    d = xy - mean[:, None, :]
    cxx = np.mean(d[..., 0] ** 2, axis=1)
    cyy = np.mean(d[..., 1] ** 2, axis=1)
    cxy = np.mean(d[..., 0] * d[..., 1], axis=1)
    yaw = 0.5 * np.arctan2(2 * cxy, cxx - cyy)
    c, sn = np.cos(yaw), np.sin(yaw)
    u = d[..., 0] * c[:, None] + d[..., 1] * sn[:, None]
    v = -d[..., 0] * sn[:, None] + d[..., 1] * c[:, None]
    u_mid = 0.5 * (u.max(axis=1) + u.min(axis=1))
    v_mid = 0.5 * (v.max(axis=1) + v.min(axis=1))
    centre = mean + np.stack([u_mid * c - v_mid * sn, u_mid * sn + v_mid * c], axis=1)
    canonical = np.stack([u - u_mid[:, None], v - v_mid[:, None], sampled[..., 2]], axis=-1)
    extent = np.stack(
        [np.ptp(u, axis=1), np.ptp(v, axis=1), sampled[..., 2].max(axis=1)], axis=1
    )
    kept = keep if index is None else index[keep]
    members = tuple(kept[order[a : a + n]] for a, n in zip(start, cnt))
    return Segments(plane, sampled.astype(np.float32), canonical.astype(np.float32), centre,
                    yaw, extent, cnt.astype(np.int64), members, len(pts))
