"""The detector: segments of a point cloud in, library objects with planar poses out.

:func:`detect_segments` classifies and fits already-cut segments
(:func:`~rmpc_jax.perception.segment.segment_cloud`) in one jitted call for all of them:
the PointNet classifies each segment (:mod:`~rmpc_jax.perception.model`) and the predicted
model is fitted to its points (:mod:`~rmpc_jax.perception.fit`). Segment counts are padded
to a power of two, so only a handful of shapes are ever compiled. :func:`clean_detections`
is the host clean-up: segments that fit no model are dropped, duplicates (one object cut in
two by an occluder) are merged, and footprints that interpenetrate by sensor noise are
pushed apart. Scenes are made from the detections in :mod:`~rmpc_jax.perception.real_to_sim`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import pathlib

import jax
import jax.numpy as jnp
import numpy as np

from rmpc_jax import library
from rmpc_jax.constants import DEFAULT_WEIGHTS
from rmpc_jax.library import RESTS
from rmpc_jax.perception import fit, model, segment, synth
from rmpc_jax.scene import Object, polygon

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
