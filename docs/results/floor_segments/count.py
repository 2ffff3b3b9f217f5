"""Segments of the car's floor clouds: how many lie at an object, how many are floor noise.

Development scenes 20-29 (3 objects, the RC car), the floor camera of the perturbed study
(``workspace_camera``), the default sensor noise, the detector's segmentation, three clouds
of each scene's first state. A segment is "at an object" when its centre is within 0.15 m
of an object's centre. Run from the repository root: ``python docs/results/floor_segments/count.py``.
"""

import mujoco
import numpy as np

from rmpc_jax.perception import load_detector, segment, sensor, workspace_camera
from rmpc_jax.perception.detect import clean_detections, detect_segments
from rmpc_jax.scene import random_scene, scene_mjcf

det = load_detector()
rows = []
for seed in range(20, 30):
    s = random_scene(seed, num_objects=3, robot="rccar")
    m = mujoco.MjModel.from_xml_string(scene_mjcf(s, "free"))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    cam = workspace_camera(s.workspace.x, s.workspace.y)
    rng = np.random.default_rng(seed)
    robot = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "robot")
    objs = np.array([[o.x, o.y] for o in s.objects])
    for _ in range(3):
        pts = sensor.render_point_cloud(m, d, cam, rng, sensor.SensorNoise(), (1, 1, 1, 0, 1, 1), robot)
        segs = segment.segment_cloud(pts, det.segment_config)
        kept = clean_detections(detect_segments(segs, det), det)
        at = np.min(np.linalg.norm(segs.centre[:, None, :2] - objs[None], axis=-1), axis=1) <= 0.15
        rows.append((seed, len(pts), len(segs), int(at.sum()), len(kept), segs.extent[~at, 2], segs.count[~at],
                     segs.extent[at, 2]))
print("seed  points  segments  at_objects  detections_kept")
for seed, p, n, a, k, *_ in rows:
    print(f"{seed:4d} {p:7d} {n:9d} {a:11d} {k:16d}")
junk_h = np.concatenate([r[5] for r in rows])
junk_n = np.concatenate([r[6] for r in rows])
obj_h = np.concatenate([r[7] for r in rows])
total, at = sum(r[2] for r in rows), sum(r[3] for r in rows)
print(f"segments {total}, at an object {at}, floor noise {total - at} ({(total - at) / total:.0%})")
print("floor-noise segments: top height mm median %.1f, p90 %.1f, max %.1f; points median %d, p90 %d, max %d"
      % (*(1e3 * np.percentile(junk_h, [50, 90, 100])), *np.percentile(junk_n, [50, 90, 100])))
print("segments at an object: top height mm min %.1f, median %.1f" % (1e3 * obj_h.min(), 1e3 * np.median(obj_h)))
print("detections kept after the clean-up: mean %.1f per cloud (3 objects)" % np.mean([r[4] for r in rows]))
