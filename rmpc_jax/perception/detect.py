"""Real-to-sim scene recomposition: a point cloud in, library objects and a Scene out.

:func:`recompose_objects` runs the detector on one cloud:

1. :func:`~rmpc_jax.perception.segment.segment_cloud` (host, NumPy): checks, RANSAC
   table plane, clustering, canonical segments;
2. one jitted call for all segments at once: the PointNet classifies each segment
   (:mod:`~rmpc_jax.perception.model`) and the predicted model is fitted to its points
   (:mod:`~rmpc_jax.perception.fit`). Segment counts are padded to a power of two, so
   only a handful of shapes are ever compiled;
3. host clean-up: segments that fit no model are dropped, duplicates (one object cut in
   two by an occluder) are merged, and footprints that interpenetrate by sensor noise are
   pushed apart.

:func:`recompose` wraps the detections into a valid :class:`~rmpc_jax.scene.Scene`, and
:func:`perceive_scene` is the closed-loop entry point: render the world's cloud, detect,
and update a template scene's object poses (categories and order unchanged), keeping the
previous pose of any object that was not seen.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import pathlib
import warnings

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from rmpc_jax import library
from rmpc_jax.library import RESTS
from rmpc_jax.perception import fit, model, segment, sensor, synth
from rmpc_jax.scene import Goal, Object, Robot, Scene, Workspace, polygon

DEFAULT_WEIGHTS = library.ASSETS_DIR / "detector" / "pointnet.npz"
MIN_BATCH = 4


@dataclasses.dataclass(frozen=True)
class Detection:
    """One detected object, in the table frame.

    Attributes:
      category: library category.
      rest: ``"upright"`` or ``"side"``.
      x, y: body centre on the table (m).
      yaw: planar orientation (rad), in (-pi, pi].
      score: classifier probability of ``category``.
      fit_rms: RMS distance of the segment's points to the fitted model (m).
      num_points: points in the segment.
      segment: index of the segment in its :class:`~rmpc_jax.perception.segment.Segments`.
    """

    category: str
    rest: str
    x: float
    y: float
    yaw: float
    score: float
    fit_rms: float
    num_points: int
    segment: int = -1

    def to_object(self) -> Object:
        """The detection as a scene :class:`~rmpc_jax.scene.Object`."""
        return Object(self.category, self.x, self.y, self.yaw, rest=self.rest)

    @property
    def footprint(self) -> library.Footprint:
        """The detected object's footprint."""
        c = library.LIBRARY[self.category]
        return library.footprint(c.shape, c.dims, self.rest)


@dataclasses.dataclass(frozen=True)
class Detector:
    """A trained detector: network weights and the detection parameters.

    Attributes:
      params: PointNet parameters.
      meta: training metadata stored with the weights.
      segment_config: the segmentation front end.
      max_fit_rms: segments whose best fit is worse than this are not objects (m).
      duplicate_overlap: same-category footprints overlapping more than this fraction of
        the smaller one are one object.
    """

    params: dict
    meta: dict
    segment_config: segment.SegmentConfig = segment.SegmentConfig()
    max_fit_rms: float = 0.012
    duplicate_overlap: float = 0.3


@functools.lru_cache(maxsize=4)
def load_detector(path: str | pathlib.Path = DEFAULT_WEIGHTS) -> Detector:
    """The detector with the weights at ``path`` (default: the shipped ones; cached)."""
    params, meta = model.load(path)
    return Detector(params, meta)


@jax.jit
def _infer(params, table: fit.ShapeTable, canonical, feats, points, centre, yaw, force):
    """Classify and fit S segments (all arrays have a leading S axis).

    ``force`` (S, 2) holds a (category, rest) index pair to fit instead of the predicted
    one, or -1 to keep the prediction.
    """
    cat_logits, rest_logits = model.apply_batch(params, canonical[:, : model.NET_POINTS], feats)
    cat = jnp.where(force[:, 0] >= 0, force[:, 0], jnp.argmax(cat_logits, axis=1))
    rest = jnp.where(force[:, 1] >= 0, force[:, 1], jnp.argmax(rest_logits, axis=1))
    planes = table.planes[cat, rest]  # (S, F, 4)
    height = table.centre_height[cat, rest]  # (S,)
    points = points[:, : fit.FIT_POINTS]
    pose, cost = jax.vmap(fit.fit_segment)(points, planes, height, centre, yaw)
    res = jax.vmap(fit.residuals)(pose, points, planes, height)  # (S, M)
    rms = jnp.sqrt(jnp.mean(res * res, axis=1))
    p_cat = jax.nn.softmax(cat_logits, axis=1)
    score = jnp.take_along_axis(p_cat, cat[:, None], axis=1)[:, 0]
    return cat, rest, score, pose, rms


def _pad(x: np.ndarray, n: int) -> np.ndarray:
    return np.concatenate([x, np.zeros((n - len(x), *x.shape[1:]), x.dtype)]) if n > len(x) else x


def detect_segments(
    segs: segment.Segments, detector: Detector, force: np.ndarray | None = None
) -> list[Detection]:
    """Classify and fit already-cut segments (no clean-up).

    Args:
      segs: the segments of one cloud (S of them).
      detector: the detector.
      force: optional (S, 2) int (category, rest) indices to fit instead of the
        network's prediction (-1: keep the prediction).

    Returns:
      One detection per segment, in segment order.
    """
    s = len(segs)
    if s == 0:
        return []
    n = max(MIN_BATCH, 1 << (s - 1).bit_length())
    feats = model.features(segs.extent, segs.count)
    force = np.full((s, 2), -1, np.int32) if force is None else np.asarray(force, np.int32)
    out = _infer(
        detector.params,
        fit.shape_table(),
        _pad(segs.canonical, n),
        _pad(feats, n),
        _pad(segs.points, n),
        _pad(segs.centre.astype(np.float32), n),
        _pad(segs.yaw.astype(np.float32), n),
        _pad(force, n),
    )
    cat, rest, score, pose, rms = (np.asarray(a)[:s] for a in out)
    return [
        Detection(synth.CATEGORIES[cat[i]], RESTS[rest[i]], float(pose[i, 0]), float(pose[i, 1]),
                  float(pose[i, 2]), float(score[i]), float(rms[i]), int(segs.count[i]), i)
        for i in range(s)
    ]


def yaw_period(category: str, rest: str) -> float:
    """Smallest yaw turn that maps the resting object onto itself (0: any turn).

    Boxes repeat every half turn (a quarter turn when their footprint is square), an
    upright can under any turn, a can on its side and an upright bottle every half turn,
    and a bottle on its side only after a full turn (its cap points one way).
    """
    c = library.LIBRARY[category]
    if c.shape == "can":
        return 0.0 if rest == "upright" else math.pi
    if c.shape == "bottle":
        return math.pi if rest == "upright" else 2 * math.pi
    fp = library.footprint(c.shape, c.dims, rest)
    return math.pi / 2 if abs(fp.half[0] - fp.half[1]) < 1e-9 else math.pi


def yaw_error(category: str, rest: str, yaw: float, yaw_true: float) -> float:
    """Absolute yaw error (rad) modulo the object's symmetry (:func:`yaw_period`)."""
    period = yaw_period(category, rest)
    if period == 0.0:
        return 0.0
    d = (yaw - yaw_true) % period
    return float(min(d, period - d))


def _footprint_area(d: Detection) -> float:
    fp = d.footprint
    return 4 * fp.half[0] * fp.half[1] if fp.kind == "box" else math.pi * fp.half[0] ** 2


def _poly(d: Detection) -> np.ndarray:
    return polygon(d.x, d.y, d.yaw, d.footprint)


def _overlap_fraction(a: Detection, b: Detection) -> float:
    """Overlap area of two footprints over the smaller area (sampled on a 2 mm grid)."""
    pa, pb = _poly(a), _poly(b)
    lo = np.maximum(pa.min(0), pb.min(0))
    hi = np.minimum(pa.max(0), pb.max(0))
    if np.any(hi <= lo):
        return 0.0
    g = np.stack(np.meshgrid(*(np.arange(lo[k], hi[k], 0.002) for k in range(2))), -1).reshape(-1, 2)
    inside = _inside_convex(g, pa) & _inside_convex(g, pb)
    area = inside.sum() * 0.002**2
    return float(area / min(_footprint_area(a), _footprint_area(b)))


def _inside_convex(pts: np.ndarray, poly: np.ndarray) -> np.ndarray:
    edges = np.roll(poly, -1, axis=0) - poly
    rel = pts[:, None, :] - poly[None, :, :]
    cross = edges[None, :, 0] * rel[..., 1] - edges[None, :, 1] * rel[..., 0]
    return np.all(cross >= 0, axis=1) | np.all(cross <= 0, axis=1)


def _penetration(pa: np.ndarray, pb: np.ndarray) -> np.ndarray | None:
    """Smallest translation (2,) of ``pb`` that separates two convex polygons, or None."""
    best, axis = np.inf, None
    for poly in (pa, pb):
        edges = np.roll(poly, -1, axis=0) - poly
        normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        a, b = pa @ normals.T, pb @ normals.T
        push_pos = a.max(0) - b.min(0)  # move b along +n
        push_neg = b.max(0) - a.min(0)  # move b along -n
        for k in range(len(normals)):
            for depth, sign in ((push_pos[k], 1.0), (push_neg[k], -1.0)):
                if depth <= 0:
                    return None
                if depth < best:
                    best, axis = depth, sign * normals[k]
    return best * axis


def clean_detections(
    dets: list[Detection], detector: Detector, gap: float = 1e-3, iterations: int = 8
) -> list[Detection]:
    """Drop non-objects, merge duplicates, and separate interpenetrating footprints."""
    dets = sorted((d for d in dets if d.fit_rms <= detector.max_fit_rms),
                  key=lambda d: -d.num_points)
    kept: list[Detection] = []
    for d in dets:
        dup = any(
            k.category == d.category and _near(k, d)
            and _overlap_fraction(k, d) > detector.duplicate_overlap
            for k in kept
        )
        if not dup:
            kept.append(d)
    # Real objects do not interpenetrate: push apart those that do, each half the way.
    radii = [k.footprint.radius for k in kept]  # the bounding circles of _near
    for _ in range(iterations):
        moved = False
        for i in range(len(kept)):
            for j in range(i + 1, len(kept)):
                a, b = kept[i], kept[j]
                if not math.hypot(a.x - b.x, a.y - b.y) < radii[i] + radii[j]:
                    continue
                pa, pb = _poly(kept[i]), _poly(kept[j])
                t = _penetration(pa, pb)
                if t is None:
                    continue
                t = t + gap * t / max(np.linalg.norm(t), 1e-12)
                kept[i] = dataclasses.replace(a, x=a.x - t[0] / 2, y=a.y - t[1] / 2)
                kept[j] = dataclasses.replace(b, x=b.x + t[0] / 2, y=b.y + t[1] / 2)
                moved = True
        if not moved:
            break
    return kept


def _near(a: Detection, b: Detection) -> bool:
    """Whether the bounding circles of two footprints meet (a cheap pre-test)."""
    return math.hypot(a.x - b.x, a.y - b.y) < a.footprint.radius + b.footprint.radius


def recompose_objects(
    points,
    camera: sensor.Camera | None = None,
    detector: Detector | None = None,
    nan_policy: str = "drop",
) -> list[Detection]:
    """Detect the library objects in a point cloud.

    Args:
      points: (P, 3) points in metres: in the world frame, or in ``camera``'s frame
        when a camera is given.
      camera: the camera that took a camera-frame cloud, or ``None``.
      detector: a :class:`Detector` (default: the shipped weights).
      nan_policy: ``"drop"`` non-finite points with a warning, or ``"raise"``.

    Returns:
      The detections, largest segment first; an empty list (with a warning) when nothing
      stands on the table.

    Raises:
      ValueError: for an empty cloud, a malformed array, a cloud not in metres, or a
        cloud without a table plane.
    """
    detector = load_detector() if detector is None else detector
    if camera is not None:
        points = camera.camera_to_world(segment.check_cloud(points, nan_policy))
    segs = segment.segment_cloud(points, detector.segment_config, nan_policy)
    if len(segs) == 0:
        warnings.warn(
            f"points: no objects above the table plane ({segs.plane.inliers} of "
            f"{segs.cloud_size} points lie on it)",
            stacklevel=2,
        )
        return []
    return clean_detections(detect_segments(segs, detector), detector)


# --------------------------------------------------------------------------- scenes


def _pick_target(dets: list[Detection], target) -> int:
    if isinstance(target, (int, np.integer)) and not isinstance(target, bool):
        if not 0 <= target < len(dets):
            raise ValueError(f"target: index {target} out of range for {len(dets)} detections")
        return int(target)
    if isinstance(target, str):
        hits = [i for i, d in enumerate(dets) if d.category == target]
        if not hits:
            found = ", ".join(sorted({d.category for d in dets}))
            raise ValueError(f"target: no {target!r} detected; detected: {found}")
        return hits[0]
    xy = np.asarray(target, np.float64)
    if xy.shape != (2,):
        raise ValueError(f"target: expected an index, a category or an (x, y) hint, got {target!r}")
    return int(np.argmin([np.hypot(d.x - xy[0], d.y - xy[1]) for d in dets]))


@functools.lru_cache(maxsize=16)
def _robot_spots(ws: Workspace, hx: float, hy: float) -> np.ndarray:
    """Candidate robot centres (K, 2) on a 2 cm grid, nearest the -x edge centre first."""
    xs = np.arange(ws.x[0] + hx + 0.01, ws.x[1] - hx, 0.02)
    ys = np.arange(ws.y[0] + hy + 0.01, ws.y[1] - hy, 0.02)
    cand = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
    home = np.array([ws.x[0], 0.5 * (ws.y[0] + ws.y[1])])
    out = cand[np.argsort(np.sum((cand - home) ** 2, axis=1), kind="stable")]
    out.flags.writeable = False
    return out


def _free_robot(objects: list[Object], ws: Workspace, robot: Robot, clearance: float = 0.03) -> Robot:
    """The robot moved to the free spot nearest the workspace's -x edge centre.

    Free means bounding circles apart by ``clearance``: conservative, and tested on
    chunks of candidate spots at a time.
    """
    rk = robot.kind_cls()
    rp = robot.resolved_params()
    spots = _robot_spots(ws, *rk.half_extents(rp))
    centres = np.array([[o.x, o.y] for o in objects])
    reach = np.array([o.footprint.radius for o in objects]) + rk.radius(rp) + clearance
    for a in range(0, len(spots), 256):
        chunk = spots[a : a + 256]
        d2 = np.sum((chunk[:, None, :] - centres[None, :, :]) ** 2, axis=-1)
        free = np.flatnonzero(np.all(d2 > reach[None, :] ** 2, axis=1))
        if len(free):
            x, y = chunk[free[0]]
            return dataclasses.replace(robot, x=float(x), y=float(y))
    raise ValueError("robot: no free place for the robot in the workspace")


def recompose(
    points,
    camera: sensor.Camera | None = None,
    *,
    target=0,
    robot: Robot | None = None,
    goal: Goal | None = None,
    workspace: Workspace | None = None,
    detector: Detector | None = None,
    nan_policy: str = "drop",
) -> Scene:
    """Recompose a validated :class:`~rmpc_jax.scene.Scene` from a point cloud.

    Args:
      points: (P, 3) cloud in metres (world frame, or ``camera``'s frame if given).
      camera: the camera of a camera-frame cloud, or ``None``.
      target: the target: an index into the detections (largest segment first), a
        category name (its largest detection), or an ``(x, y)`` hint (nearest detection).
      robot: the robot (kind and pose, from proprioception); default: a pusher at the free
        spot nearest the workspace's -x edge.
      goal: the goal; default: the target's own position (tolerance 5 cm).
      workspace: the table area; default: the scene default (2 m x 2 m), and detections
        whose footprint leaves it are dropped with a warning.
      detector: default: the shipped weights.
      nan_policy: see :func:`recompose_objects`.

    Raises:
      ValueError: for the cloud problems of :func:`recompose_objects`, when no object is
        detected, or when the supplied robot, goal or target make the scene invalid.
    """
    dets = recompose_objects(points, camera, detector, nan_policy)
    ws = Workspace() if workspace is None else workspace
    lo, hi = np.array([ws.x[0], ws.y[0]]), np.array([ws.x[1], ws.y[1]])
    inside = [d for d, p in zip(dets, map(_poly, dets)) if np.all((p >= lo) & (p <= hi))]
    if len(inside) < len(dets):
        warnings.warn(f"points: dropped {len(dets) - len(inside)} detections outside the workspace",
                      stacklevel=2)
    if not inside:
        raise ValueError("points: no objects detected; a scene needs at least the target")
    t = _pick_target(inside, target)
    objects = [d.to_object() for d in inside]
    if goal is None:
        goal = Goal(objects[t].x, objects[t].y, 0.05)
    robot = _free_robot(objects, ws, Robot()) if robot is None else robot
    scene = Scene(ws, robot, tuple(objects), t, goal)
    scene.validate()
    return scene


# --------------------------------------------------------------------------- closed loop


def _assign(template: Scene, detections: list[Detection], max_distance: float) -> list[tuple[int, int]]:
    """Hungarian pairs (template object, detection) within ``max_distance``.

    A detection of another category costs an extra ``max_distance``.
    """
    from scipy.optimize import linear_sum_assignment

    if not detections:
        return []
    txy = np.array([[o.x, o.y] for o in template.objects])
    dxy = np.array([[d.x, d.y] for d in detections])
    dist = np.linalg.norm(txy[:, None, :] - dxy[None, :, :], axis=-1)
    other = np.array([[o.category != d.category for d in detections] for o in template.objects])
    feasible = dist <= max_distance
    rows, cols = linear_sum_assignment(np.where(feasible, dist + max_distance * other, 1e6))
    return [(int(i), int(j)) for i, j in zip(rows, cols) if feasible[i, j]]


def _apply(
    template: Scene, detections: list[Detection], pairs: list[tuple[int, int]]
) -> tuple[Scene, np.ndarray]:
    objs = list(template.objects)
    matched = np.zeros(len(objs), bool)
    for i, j in pairs:
        o, d = objs[i], detections[j]
        period = yaw_period(o.category, o.rest) if o.category in library.LIBRARY else math.pi
        yaw = o.yaw if period == 0 else d.yaw + period * round((o.yaw - d.yaw) / period)
        objs[i] = dataclasses.replace(o, x=d.x, y=d.y, yaw=float(yaw))
        matched[i] = True
    return dataclasses.replace(template, objects=tuple(objs)), matched


def match_template(
    template: Scene, detections: list[Detection], max_distance: float = 0.1
) -> tuple[Scene, np.ndarray]:
    """Update the template's object poses from detections (Hungarian matching).

    A template object and a detection can match when their centres are within
    ``max_distance``; a detection of another category costs an extra ``max_distance``
    (categories are trusted from the template). Matched objects take the detected
    position and the detected yaw turned by the object's symmetry period to lie nearest
    the previous yaw; unmatched objects keep their previous pose. Categories, rests and
    order are the template's, so the planner's compiled template is reused.

    Returns:
      The updated scene (not re-validated: sensor noise may leave footprints touching or
      interpenetrating by millimetres) and the (N,) bool mask of matched objects.
    """
    return _apply(template, detections, _assign(template, detections, max_distance))


def perceive_scene(
    mj_model: mujoco.MjModel,
    mj_data: mujoco.MjData,
    camera: sensor.Camera,
    rng: np.random.Generator | None,
    template: Scene,
    *,
    noise: sensor.SensorNoise = sensor.SensorNoise(),
    detector: Detector | None = None,
    geomgroup=(1, 1, 1, 0, 1, 1),
    exclude_body: int | None = None,
    max_distance: float = 0.1,
) -> Scene:
    """One perception step of a closed loop: render, detect, update the template.

    Detections are matched to the template's objects (:func:`match_template`); a matched
    segment that the network classified differently from its template object is fitted
    again with the template's model, since the template's categories are known.

    Args:
      mj_model: the world (``scene_mjcf(scene, "free")``, or a planar model built with
        visual geoms).
      mj_data: its data, geom poses up to date.
      camera: the camera.
      rng: numpy generator of the sensor noise (``None`` only with a noiseless sensor).
      template: the scene of the previous step (same categories and order each step).
      noise: the sensor model.
      detector: default: the shipped weights.
      geomgroup: geom groups the camera sees; the default hides group 3, the planar
        model's collision prisms.
      exclude_body: body whose geoms are invisible; default: the body named ``robot``
        (robot self-filtering), if there is one.
      max_distance: largest distance between a detection and the object's previous
        position for them to match (m).

    Returns:
      ``template`` with the poses of the detected objects updated; when the cloud cannot
      be used (empty, no table, nothing on it) the template is returned unchanged with a
      warning.
    """
    detector = load_detector() if detector is None else detector
    if exclude_body is None:
        exclude_body = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, "robot")
    points = sensor.render_point_cloud(mj_model, mj_data, camera, rng, noise, geomgroup,
                                       exclude_body)
    try:
        segs = segment.segment_cloud(points, detector.segment_config)
    except ValueError as e:
        warnings.warn(f"perceive_scene: keeping the previous poses: {e}", stacklevel=2)
        return template
    if len(segs) == 0:
        warnings.warn("perceive_scene: keeping the previous poses: nothing on the table",
                      stacklevel=2)
        return template
    dets = clean_detections(detect_segments(segs, detector), detector)
    pairs = _assign(template, dets, max_distance)
    force = np.full((len(segs), 2), -1, np.int32)
    for i, j in pairs:
        o, d = template.objects[i], dets[j]
        if o.category in library.LIBRARY and (o.category, o.rest) != (d.category, d.rest):
            force[d.segment] = (synth.CATEGORIES.index(o.category), RESTS.index(o.rest))
    if np.any(force >= 0):
        refit = detect_segments(segs, detector, force)
        dets = [refit[d.segment] if force[d.segment, 0] >= 0 else d for d in dets]
    return _apply(template, dets, pairs)[0]
