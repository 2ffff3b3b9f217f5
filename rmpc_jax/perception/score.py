"""Scores of scene recomposition against ground truth, for the recomposition study.

:func:`score_scene` matches one scene's detections to its true objects and records, per
object, whether it was found and classified right and how far off its pose is;
:func:`summarise` and :func:`per_category` aggregate those records. :func:`ablations`
scores the pose without the model fit, a trimesh ICP and DBSCAN clustering on the same
scenes. ``python -m experiments.recompose_eval`` runs them on held-out drop scenes.

Matching: a detection matches a true object when the categories agree and the centres are
within :data:`MATCH_RADIUS` (Hungarian matching); category accuracy counts detections within
:data:`ASSOCIATE_RADIUS` of any category.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
from tqdm import tqdm

from rmpc_jax import library
from rmpc_jax.perception import detect, real_to_sim, segment, synth, views

MATCH_RADIUS = 0.03
ASSOCIATE_RADIUS = 0.05


def _hungarian(cost: np.ndarray, feasible: np.ndarray) -> list[tuple[int, int]]:
    from scipy.optimize import linear_sum_assignment

    if cost.size == 0:
        return []
    rows, cols = linear_sum_assignment(np.where(feasible, cost, 1e6))
    return [(int(i), int(j)) for i, j in zip(rows, cols) if feasible[i, j]]


def _same_rest(category: str, a: str, b: str) -> bool:
    if a == b:
        return True
    c = library.LIBRARY[category]
    return library.footprint(c.shape, c.dims, a) == library.footprint(c.shape, c.dims, b)


def score_scene(
    sample: views.SynthSample, dets: list[detect.Detection], min_visibility: float
) -> dict:
    """Per-object records of one scene: matches, errors, visibility."""
    gts = [(k, o) for k, o in enumerate(sample.objects) if o.on_table]
    gxy = np.array([[o.x, o.y] for _, o in gts]).reshape(-1, 2)
    dxy = np.array([[d.x, d.y] for d in dets]).reshape(-1, 2)
    dist = np.linalg.norm(gxy[:, None, :] - dxy[None, :, :], axis=-1)
    same = np.array([[o.category == d.category for d in dets] for _, o in gts]).reshape(dist.shape)
    match = dict(_hungarian(dist, same & (dist <= MATCH_RADIUS)))
    assoc = dict(_hungarian(dist, dist <= ASSOCIATE_RADIUS))
    records = []
    for i, (k, o) in enumerate(gts):
        rec = {
            "seed": sample.seed,
            "category": o.category,
            "rest": o.rest,
            "visibility": float(sample.visibility[k]),
            "visible": bool(sample.visibility[k] >= min_visibility),
            "matched": i in match,
            "associated": i in assoc,
            "category_correct": i in assoc and dets[assoc[i]].category == o.category,
        }
        if i in match:
            d = dets[match[i]]
            rec["position_error"] = float(dist[i, match[i]])
            if o.rest != "other":
                rec["rest_correct"] = _same_rest(o.category, d.rest, o.rest)
                if rec["rest_correct"]:
                    rec["yaw_error"] = detect.yaw_error(o.category, o.rest, d.yaw, o.yaw)
        records.append(rec)
    return {
        "records": records,
        "detections": len(dets),
        "true_positives": len(match),
    }


def summarise(scored: list[dict]) -> dict:
    """Aggregate metrics over scored scenes."""
    recs = [r for s in scored for r in s["records"]]
    vis = [r for r in recs if r["visible"]]
    dets = sum(s["detections"] for s in scored)
    tp = sum(s["true_positives"] for s in scored)
    assoc = [r for r in vis if r["associated"]]
    pos = np.array([r["position_error"] for r in recs if "position_error" in r])
    yaw = np.degrees([r["yaw_error"] for r in recs if "yaw_error" in r])
    rest = [r["rest_correct"] for r in recs if "rest_correct" in r]

    def q(a, p):
        return float(np.quantile(a, p)) if len(a) else float("nan")

    return {
        "scenes": len(scored),
        "objects": len(recs),
        "visible_objects": len(vis),
        "detections": dets,
        "precision": tp / dets if dets else float("nan"),
        "recall_visible": float(np.mean([r["matched"] for r in vis])) if vis else float("nan"),
        "recall_all": float(np.mean([r["matched"] for r in recs])) if recs else float("nan"),
        "category_accuracy_visible": float(np.mean([r["category_correct"] for r in assoc]))
        if assoc else float("nan"),
        "category_accuracy_end_to_end": float(np.mean([r["category_correct"] for r in vis]))
        if vis else float("nan"),
        "rest_accuracy": float(np.mean(rest)) if rest else float("nan"),
        "position_error_median_m": q(pos, 0.5),
        "position_error_p90_m": q(pos, 0.9),
        "yaw_error_median_deg": q(yaw, 0.5),
        "yaw_error_p90_deg": q(yaw, 0.9),
        "rest_other_fraction": float(np.mean([r["rest"] == "other" for r in recs])) if recs else 0.0,
    }


def per_category(scored: list[dict]) -> list[dict]:
    """Metrics per category."""
    rows = []
    for name in synth.CATEGORIES:
        sub = [{"records": [r for r in s["records"] if r["category"] == name],
                "detections": 0, "true_positives": 0} for s in scored]
        m = summarise(sub)
        rows.append({
            "category": name,
            "visible_objects": m["visible_objects"],
            "recall_visible": m["recall_visible"],
            "category_accuracy_visible": m["category_accuracy_visible"],
            "position_error_median_m": m["position_error_median_m"],
            "yaw_error_median_deg": m["yaw_error_median_deg"],
        })
    return rows


def icp_pose(points: np.ndarray, det: detect.Detection) -> tuple[float, float, float]:
    """6-DoF trimesh ICP of the library model onto a segment, from the segment's principal axes.

    The model is 3000 points sampled on the mesh surface (trimesh's mesh-query ICP needs
    ``rtree``, which is not a dependency; it then uses a scipy k-d tree).
    """
    import trimesh

    c = library.LIBRARY[det.category]
    mesh = library.mesh_for(c.shape, c.dims)
    if mesh is None:
        mesh = trimesh.creation.box(extents=c.dims)
    surface, _ = trimesh.sample.sample_surface(mesh, 3000, seed=0)
    rest = synth.rest_rotation(det.rest)
    h = det.footprint.height / 2
    init = np.eye(4)
    cy, sy = math.cos(det.yaw), math.sin(det.yaw)
    init[:3, :3] = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]]) @ rest
    init[:3, 3] = [det.x, det.y, h]
    # trimesh aligns a to b: move the mesh's samples onto the points via the inverse.
    m, _, _ = trimesh.registration.icp(points, surface, initial=np.linalg.inv(init),
                                       max_iterations=10)
    pose = np.linalg.inv(m)
    r = pose[:3, :3] @ rest.T
    return float(pose[0, 3]), float(pose[1, 3]), float(math.atan2(r[1, 0], r[0, 0]))


def ablations(samples: list[views.SynthSample], detector: detect.Detector, min_vis: float) -> dict:
    """Pose without the fit, with trimesh ICP, and DBSCAN clustering, on the given scenes."""
    out = {}
    variants = {"pca_only": [], "trimesh_icp": [], "model_fit": []}
    t_icp, n_icp = 0.0, 0
    for s in tqdm(samples, desc="ablations", unit="scene"):
        segs = segment.segment_cloud(s.points, detector.segment_config)
        dets = detect.detect_segments(segs, detector)
        pca = [dataclasses.replace(d, x=float(segs.centre[i, 0]), y=float(segs.centre[i, 1]),
                                   yaw=float(segs.yaw[i])) for i, d in enumerate(dets)]
        icp = []
        for i, d in enumerate(pca):
            pts = s.points[segs.members[i]].astype(np.float64)
            pts = pts[:: max(1, len(pts) // 300)]
            t0 = time.perf_counter()
            x, y, yaw = icp_pose(pts, d)
            t_icp += time.perf_counter() - t0
            n_icp += 1
            icp.append(dataclasses.replace(d, x=x, y=y, yaw=yaw))
        variants["pca_only"].append(score_scene(s, detect.clean_detections(pca, detector), min_vis))
        variants["trimesh_icp"].append(score_scene(s, detect.clean_detections(icp, detector), min_vis))
        variants["model_fit"].append(score_scene(s, detect.clean_detections(dets, detector), min_vis))
    for k, v in variants.items():
        out[k] = summarise(v)
    out["trimesh_icp"]["ms_per_object"] = 1000 * t_icp / max(n_icp, 1)
    db = dataclasses.replace(detector, segment_config=dataclasses.replace(
        detector.segment_config, method="dbscan"))
    scored, times = [], []
    for s in samples:
        t0 = time.perf_counter()
        dets = real_to_sim.recompose_objects(s.points, detector=db)
        times.append(time.perf_counter() - t0)
        scored.append(score_scene(s, dets, min_vis))
    out["dbscan"] = {**summarise(scored), "ms_per_cloud": 1000 * float(np.mean(times))}
    return out
