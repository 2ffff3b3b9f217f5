"""Evaluate scene recomposition on held-out drop scenes: ``python -m experiments.recompose_eval``.

Scenes come from seeds ``--seed-start ...`` (default
:data:`rmpc_jax.perception.synth.HELDOUT_SEED_START`; training uses seeds below it), with
4-8 objects each, rendered from one randomised camera (occlusion included). For every
scene the shipped detector runs :func:`rmpc_jax.perception.recompose` and the results are
scored against the ground truth:

* **detection precision / recall**: a detection matches a ground-truth object when the
  categories agree and the centres are within 3 cm (Hungarian matching); recall counts
  *visible* objects (visibility fraction >= ``--min-visibility``);
* **category accuracy**: over visible objects with a detection within 5 cm (any
  category), the fraction classified right;
* **rest accuracy**: upright/side, counting footprint-identical rests as equal;
* **position error**: centre distance of matched pairs (median, p90);
* **yaw error**: of matched pairs, modulo each object's symmetry
  (:func:`rmpc_jax.perception.yaw_period`: boxes 180 degrees, upright cans any angle);
  objects resting in no scene orientation (``rest == "other"``) are left out of the
  rest and yaw scores;
* **FPS** of ``recompose`` (after a warm-up that compiles every batch size), by wall
  clock and by process CPU time (the machine may be shared), and a per-stage breakdown.

``--ablations`` also scores, on the first ``--ablation-scenes`` scenes, the pose without
the model fit (principal axes only), a 6-DoF trimesh ICP against the library mesh from
the same start, and DBSCAN instead of grid clustering.

Writes ``recompose_eval.json`` (and ``per_category.csv``) into ``--out``.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import os
import pathlib
import platform
import time

import numpy as np
from tqdm import tqdm

from rmpc_jax import library
from rmpc_jax.perception import detect, segment, synth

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
    sample: synth.SynthSample, dets: list[detect.Detection], min_visibility: float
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


def _icp_pose(points: np.ndarray, det: detect.Detection) -> tuple[float, float, float]:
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


def ablations(samples: list[synth.SynthSample], detector: detect.Detector, min_vis: float) -> dict:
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
            x, y, yaw = _icp_pose(pts, d)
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
        dets = detect.recompose_objects(s.points, detector=db)
        times.append(time.perf_counter() - t0)
        scored.append(score_scene(s, dets, min_vis))
    out["dbscan"] = {**summarise(scored), "ms_per_cloud": 1000 * float(np.mean(times))}
    return out


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=pathlib.Path, required=True)
    p.add_argument("--scenes", type=int, default=300)
    p.add_argument("--seed-start", type=int, default=synth.HELDOUT_SEED_START)
    p.add_argument("--min-visibility", type=float, default=0.25)
    p.add_argument("--weights", type=pathlib.Path, default=detect.DEFAULT_WEIGHTS)
    p.add_argument("--fps-repeats", type=int, default=3, help="timed recompose calls per cloud")
    p.add_argument("--ablations", action="store_true")
    p.add_argument("--ablation-scenes", type=int, default=40)
    args = p.parse_args(argv)
    if args.seed_start < synth.HELDOUT_SEED_START:
        raise ValueError(f"--seed-start: held-out seeds start at {synth.HELDOUT_SEED_START}")
    args.out.mkdir(parents=True, exist_ok=True)
    detector = detect.load_detector(args.weights)
    load0 = os.getloadavg()

    samples, t_gen = [], 0.0
    for seed in tqdm(range(args.seed_start, args.seed_start + args.scenes), desc="drop scenes",
                     unit="scene"):
        t0 = time.perf_counter()
        samples.append(synth.render_view(synth.make_drop_scene(seed), 0))
        t_gen += time.perf_counter() - t0

    # Warm-up: compile every batch size the clouds need (brax-style: drop compile runs).
    for s in samples[:20]:
        detect.recompose_objects(s.points, detector=detector)
    scored, times, cpu, fails = [], [], [], []
    stage = {"segment": [], "network_and_fit": [], "clean": [], "scene": []}
    for s in tqdm(samples, desc="recompose", unit="scene"):
        dets = detect.recompose_objects(s.points, detector=detector)
        scored.append(score_scene(s, dets, args.min_visibility))
        best, best_cpu = np.inf, np.inf
        for _ in range(args.fps_repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                detect.recompose(s.points, detector=detector)
            except ValueError as e:
                fails.append(f"{s.seed}: {e}")
            best = min(best, time.perf_counter() - t0)
            best_cpu = min(best_cpu, time.process_time() - c0)
        times.append(best)
        cpu.append(best_cpu)
        t0 = time.perf_counter()
        segs = segment.segment_cloud(s.points, detector.segment_config)
        t1 = time.perf_counter()
        raw = detect.detect_segments(segs, detector)
        t2 = time.perf_counter()
        clean = detect.clean_detections(raw, detector)
        t3 = time.perf_counter()
        if clean:
            try:
                detect.recompose(s.points, detector=detector)
            except ValueError:
                pass
        t4 = time.perf_counter()
        stage["segment"].append(t1 - t0)
        stage["network_and_fit"].append(t2 - t1)
        stage["clean"].append(t3 - t2)
        stage["scene"].append((t4 - t3) - (t3 - t0))  # recompose minus its detection part
    times = np.array(times)
    summary = summarise(scored)
    n_obj = np.array([len(s.objects) for s in samples])
    fps = {
        "fps_mean": float(1.0 / np.mean(times)),
        "ms_mean": float(1000 * np.mean(times)),
        "ms_median": float(1000 * np.median(times)),
        "ms_p95": float(1000 * np.quantile(times, 0.95)),
        "ms_by_num_objects": {int(n): float(1000 * np.mean(times[n_obj == n])) for n in np.unique(n_obj)},
        "ms_stage_mean": {k: float(1000 * np.mean(v)) for k, v in stage.items()},
        "cpu_ms_mean": float(1000 * np.mean(cpu)),
        "fps_cpu_time": float(1.0 / np.mean(cpu)),
        "timing": f"best of {args.fps_repeats} calls per cloud, after a warm-up; fps_mean is "
                  "wall clock, fps_cpu_time is process CPU time (what an idle machine would "
                  "give when other jobs share the cores)",
    }
    result = {
        "machine": {
            "cpus": os.cpu_count(),
            "processor": platform.processor() or platform.machine(),
            "python": platform.python_version(),
            "load_average_start": load0,
            "load_average_end": os.getloadavg(),
        },
        "seeds": [args.seed_start, args.seed_start + args.scenes - 1],
        "weights": str(args.weights),
        "train_seeds": detector.meta.get("train_seeds"),
        "min_visibility": args.min_visibility,
        "mean_points_per_cloud": float(np.mean([len(s.points) for s in samples])),
        "generator_scenes_per_second": args.scenes / t_gen,
        **summary,
        **fps,
        "recompose_failures": fails[:20],
        "num_recompose_failures": len(fails),
        "goals": {
            "category_accuracy_visible>=0.95": summary["category_accuracy_visible"] >= 0.95,
            "position_error_median<=0.01": summary["position_error_median_m"] <= 0.01,
            "yaw_error_median<=5deg": summary["yaw_error_median_deg"] <= 5.0,
            "fps>=60": fps["fps_mean"] >= 60,
        },
    }
    if args.ablations:
        result["ablations"] = ablations(samples[: args.ablation_scenes], detector,
                                        args.min_visibility)
    rows = per_category(scored)
    with open(args.out / "per_category.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    result["per_category"] = rows
    (args.out / "recompose_eval.json").write_text(json.dumps(result, indent=2))
    keys = ["precision", "recall_visible", "category_accuracy_visible", "rest_accuracy",
            "position_error_median_m", "yaw_error_median_deg", "fps_mean"]
    print(json.dumps({k: result[k] for k in keys}, indent=2))
    print(f"wrote {args.out / 'recompose_eval.json'}")


if __name__ == "__main__":
    main()
