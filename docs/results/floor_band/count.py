"""The closed loop's clouds with the fixed and the range-grown height band: segments, accuracy, time.

The protocol of ``../floor_segments/count.py``: development scenes 20-29 (3 objects), the RC
car's floor and, as a check, the pusher's table, each with its closed-loop camera
(``workspace_camera``), the default sensor noise, three clouds of each scene's first state. For each band (``band_sigmas`` 0 = the fixed 8 mm band, the old
segmentation; the others pass the camera to ``segment_cloud``) every cloud is segmented,
detected and cleaned up as ``recompose_objects`` does, and scored against the true poses: a
segment is "at an object" when its centre is within 0.15 m of one; an object is found when a
kept detection of its category lies within 3 cm (Hungarian); its yaw error is modulo symmetry.
Time: segmentation, detector + clean-up (after a warm-up that compiles every batch size),
best of 3, and the render (``render_point_cloud``) for scale. Run from the repository root:
``PYTHONPATH=. python docs/results/floor_band/count.py ROBOT [band_sigmas ...]``.
"""

import dataclasses
import sys
import time

import mujoco
import numpy as np
from scipy.optimize import linear_sum_assignment

from rmpc_jax.perception import load_detector, segment, sensor, workspace_camera
from rmpc_jax.perception.detect import clean_detections, detect_segments, yaw_error
from rmpc_jax.scene import random_scene, scene_mjcf

robot_kind = sys.argv[1]
bands = [float(a) for a in sys.argv[2:]] or [0.0, 2.5]
det = load_detector()
clouds, t_render = [], []
for seed in range(20, 30):
    s = random_scene(seed, num_objects=3, robot=robot_kind)
    m = mujoco.MjModel.from_xml_string(scene_mjcf(s, "free"))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    cam = workspace_camera(s.workspace.x, s.workspace.y)
    rng = np.random.default_rng(seed)
    robot = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "robot")
    for _ in range(3):
        t0 = time.perf_counter()
        pts = sensor.render_point_cloud(m, d, cam, rng, sensor.SensorNoise(), (1, 1, 1, 0, 1, 1), robot)
        t_render.append(time.perf_counter() - t0)
        clouds.append((seed, s, cam, pts))
print(f"{robot_kind}: {len(clouds)} clouds, {np.mean([len(c[3]) for c in clouds]):.0f} points each; "
      f"render {1e3 * np.median(t_render):.1f} ms median")


def run(cfg, cam, pts):
    segs = segment.segment_cloud(pts, cfg, camera=cam if cfg.band_sigmas > 0 else None)
    return segs, clean_detections(detect_segments(segs, d2), d2)


for k in bands:
    cfg = dataclasses.replace(det.segment_config, band_sigmas=k)
    d2 = dataclasses.replace(det, segment_config=cfg)
    for _, _, cam, pts in clouds:  # warm-up: compile every padded batch size
        run(cfg, cam, pts)
    rows, pos, yaw, t_seg, t_det, misses = [], [], [], [], [], []
    found = right = total = 0
    for seed, s, cam, pts in clouds:
        best_s = best_d = np.inf
        for _ in range(3):
            t0 = time.perf_counter()
            segs = segment.segment_cloud(pts, cfg, camera=cam if k > 0 else None)
            t1 = time.perf_counter()
            kept = clean_detections(detect_segments(segs, d2), d2)
            t2 = time.perf_counter()
            best_s, best_d = min(best_s, t1 - t0), min(best_d, t2 - t1)
        t_seg.append(best_s)
        t_det.append(best_d)
        objs = np.array([[o.x, o.y] for o in s.objects])
        at = (np.min(np.linalg.norm(segs.centre[:, None, :2] - objs[None], axis=-1), axis=1) <= 0.15
              if len(segs) else np.zeros(0, bool))
        rows.append((seed, len(segs), int(at.sum()), len(kept)))
        if kept:
            dxy = np.array([[q.x, q.y] for q in kept])
            dist = np.linalg.norm(objs[:, None] - dxy[None], axis=-1)
            same = np.array([[o.category == q.category for q in kept] for o in s.objects])
            ok = same & (dist <= 0.03)
            r, c = linear_sum_assignment(np.where(ok, dist, 1e6))
            hit = {i for i, j in zip(r, c) if ok[i, j]}
            for i, o in enumerate(s.objects):
                if i not in hit:
                    j = int(np.argmin(dist[i]))
                    misses.append(f"{seed} {o.category} at {np.linalg.norm([o.x, o.y, 0] - cam.position):.2f} m"
                                  f" from the camera: nearest detection {kept[j].category} {1e3 * dist[i, j]:.0f} mm")
            for i, j in zip(r, c):
                if ok[i, j]:
                    found += 1
                    pos.append(dist[i, j])
                    o = s.objects[i]
                    yaw.append(np.degrees(yaw_error(o.category, o.rest, kept[j].yaw, o.yaw)))
            near = dist <= 0.05
            r, c = linear_sum_assignment(np.where(near, dist, 1e6))
            right += sum(bool(near[i, j] and same[i, j]) for i, j in zip(r, c))
            total += sum(bool(near[i, j]) for i, j in zip(r, c))
    n, a = sum(r[1] for r in rows), sum(r[2] for r in rows)
    print(f"\n== band_sigmas {k:g} ({'fixed 8 mm band' if k == 0 else 'range-grown band, camera given'})")
    print("seed  segments  at_objects  detections_kept")
    for seed, sn, sa, sk in rows:
        print(f"{seed:4d} {sn:9d} {sa:11d} {sk:16d}")
    print(f"segments {n} ({n / len(rows):.1f} per cloud), at an object {a}, floor noise {n - a} "
          f"({(n - a) / max(n, 1):.1%})")
    print(f"detections kept: mean {np.mean([r[3] for r in rows]):.2f} per cloud (3 objects)")
    print(f"objects found (category right, within 3 cm): {found} of {3 * len(rows)}; category "
          f"accuracy (a detection within 5 cm) {right}/{total}; position error median "
          f"{1e3 * np.median(pos):.2f} mm, p90 {1e3 * np.percentile(pos, 90):.2f}; yaw error median "
          f"{np.median(yaw):.2f} deg, p90 {np.percentile(yaw, 90):.2f}")
    print("not found:", "; ".join(misses) or "none")
    t = np.array(t_seg) + np.array(t_det)
    print(f"time per cloud (best of 3): segmentation {1e3 * np.mean(t_seg):.1f} ms, detector + "
          f"clean-up {1e3 * np.mean(t_det):.1f} ms, both {1e3 * np.mean(t):.1f} ms "
          f"({1 / np.mean(t):.0f} FPS without the render)")
