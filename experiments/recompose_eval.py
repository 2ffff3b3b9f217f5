"""Evaluate scene recomposition on held-out drop scenes: ``python -m experiments.recompose_eval``.

Scenes come from seeds ``--seed-start ...`` (default
:data:`rmpc_jax.scene.HELDOUT_SEED_START`; training uses seeds below it), with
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
``--with-camera`` hands ``recompose`` each cloud in its camera's frame with the camera, so
that segmentation's range-grown height band applies (as in the closed loop, whose
``perceive_scene`` knows its camera); by default the world-frame clouds get the fixed band.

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
import json
import os
import pathlib
import platform
import time

# The parser reads light constants only, so that --help answers without importing JAX.
from rmpc_jax.constants import DEFAULT_WEIGHTS, HELDOUT_SEED_START


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=pathlib.Path, required=True)
    p.add_argument("--scenes", type=int, default=300)
    p.add_argument("--seed-start", type=int, default=HELDOUT_SEED_START)
    p.add_argument("--min-visibility", type=float, default=0.25)
    p.add_argument("--weights", type=pathlib.Path, default=DEFAULT_WEIGHTS)
    p.add_argument("--fps-repeats", type=int, default=3, help="timed recompose calls per cloud")
    p.add_argument("--with-camera", action="store_true",
                   help="camera-frame clouds with their camera: the range-grown height band")
    p.add_argument("--ablations", action="store_true")
    p.add_argument("--ablation-scenes", type=int, default=40)
    args = p.parse_args(argv)
    if args.seed_start < HELDOUT_SEED_START:
        raise ValueError(f"--seed-start: held-out seeds start at {HELDOUT_SEED_START}")
    import numpy as np
    from tqdm import tqdm

    from rmpc_jax.perception import detect, real_to_sim, segment, synth, views
    from rmpc_jax.perception.score import ablations, per_category, score_scene, summarise

    args.out.mkdir(parents=True, exist_ok=True)
    detector = detect.load_detector(args.weights)
    load0 = os.getloadavg()

    samples, t_gen = [], 0.0
    for seed in tqdm(range(args.seed_start, args.seed_start + args.scenes), desc="drop scenes",
                     unit="scene"):
        t0 = time.perf_counter()
        samples.append(views.render_view(synth.make_drop_scene(seed), 0))
        t_gen += time.perf_counter() - t0

    def cloud(s):
        """The cloud and camera ``recompose`` is handed."""
        return (s.camera.world_to_camera(s.points), s.camera) if args.with_camera else (s.points, None)

    # Warm-up: compile every batch size the clouds need (brax-style: drop compile runs).
    for s in samples[:20]:
        real_to_sim.recompose_objects(*cloud(s), detector=detector)
    scored, times, cpu, fails = [], [], [], []
    stage = {"segment": [], "network_and_fit": [], "clean": [], "scene": []}
    for s in tqdm(samples, desc="recompose", unit="scene"):
        points, camera = cloud(s)
        dets = real_to_sim.recompose_objects(points, camera, detector=detector)
        scored.append(score_scene(s, dets, args.min_visibility))
        best, best_cpu = np.inf, np.inf
        for _ in range(args.fps_repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                real_to_sim.recompose(points, camera, detector=detector)
            except ValueError as e:
                fails.append(f"{s.seed}: {e}")
            best = min(best, time.perf_counter() - t0)
            best_cpu = min(best_cpu, time.process_time() - c0)
        times.append(best)
        cpu.append(best_cpu)
        t0 = time.perf_counter()
        segs = segment.segment_cloud(s.points, detector.segment_config, camera=camera)
        t1 = time.perf_counter()
        raw = detect.detect_segments(segs, detector)
        t2 = time.perf_counter()
        clean = detect.clean_detections(raw, detector)
        t3 = time.perf_counter()
        if clean:
            try:
                real_to_sim.recompose(points, camera, detector=detector)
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
        "with_camera": args.with_camera,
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
