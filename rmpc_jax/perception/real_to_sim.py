"""Real-to-sim scene recomposition: a point cloud in, library objects and a Scene out.

:func:`recompose_objects` runs the detector (:mod:`~rmpc_jax.perception.detect`) on one
cloud: segmentation (:func:`~rmpc_jax.perception.segment.segment_cloud`: checks, RANSAC
table plane, clustering, canonical segments), one jitted classification and fit of every
segment (:func:`~rmpc_jax.perception.detect.detect_segments`) and the host clean-up
(:func:`~rmpc_jax.perception.detect.clean_detections`).

:func:`recompose` wraps the detections into a valid :class:`~rmpc_jax.scene.Scene`, and
:func:`perceive_scene` is the closed-loop entry point: render the world's cloud, detect,
and update a template scene's object poses (categories and order unchanged), keeping the
previous pose of any object that was not seen.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import warnings

import mujoco
import numpy as np

from rmpc_jax import library
from rmpc_jax.library import RESTS
from rmpc_jax.perception import segment, sensor, synth
from rmpc_jax.perception.detect import (
    Detection,
    Detector,
    clean_detections,
    detect_segments,
    load_detector,
    yaw_period,
)
from rmpc_jax.scene import Goal, Object, Robot, Scene, Workspace, polygon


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
      camera: the camera that took a camera-frame cloud (it also sizes segmentation's
        range-grown height band), or ``None``.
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
    segs = segment.segment_cloud(points, detector.segment_config, nan_policy, camera)
    if len(segs) == 0:
        warnings.warn(
            f"points: no objects above the table plane ({segs.plane.inliers} of "
            f"{segs.cloud_size} points lie on it)",
            stacklevel=2,
        )
        return []
    return clean_detections(detect_segments(segs, detector), detector)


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
    inside = [d for d, p in zip(dets, (polygon(d.x, d.y, d.yaw, d.footprint) for d in dets)) if np.all((p >= lo) & (p <= hi))]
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
      noise: the sensor model (it also sizes segmentation's range-grown height band).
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
        config = detector.segment_config
        if config.noise != noise:  # the height band is sized for the sensor that rendered
            config = dataclasses.replace(config, noise=noise)
        segs = segment.segment_cloud(points, config, camera=camera)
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
