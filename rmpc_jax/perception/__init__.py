"""Real-to-sim scene recomposition: depth point clouds to library objects to a Scene.

Data flows through the modules in this order:

* ``sensor``  – a simulated pinhole depth camera (``mj_multiRay`` ray casting, noise);
* ``cloud_io`` – point-cloud files (``.npy``, ``.ply``);
* ``synth``   – synthetic scenes: library objects dropped onto a table in C MuJoCo, with
  ground truth;
* ``views``   – their rendered views, from randomised cameras, with visibility;
* ``segment`` – cloud checks, RANSAC table plane, Euclidean clustering into segments;
* ``model``   – the PointNet segment classifier (category, resting orientation);
* ``fit``     – planar pose by fitting the library model to a segment;
* ``detect``  – the detector: classify and fit the segments of one cloud, then clean up;
* ``real_to_sim`` – :func:`recompose`, :func:`recompose_objects` and the closed-loop
  :func:`perceive_scene`.
* ``score``   – recomposition scored against ground truth (``experiments.recompose_eval``;
  not imported here).

Nothing is loaded at import; the shipped weights (``assets/detector``) are read on the
first detection.
"""

from rmpc_jax.perception.cloud_io import load_point_cloud, save_point_cloud
from rmpc_jax.perception.detect import Detection, Detector, load_detector, yaw_error, yaw_period
from rmpc_jax.perception.real_to_sim import (
    match_template,
    perceive_scene,
    recompose,
    recompose_objects,
)
from rmpc_jax.perception.segment import SegmentConfig, segment_cloud
from rmpc_jax.perception.sensor import (
    NOISELESS,
    Camera,
    SensorNoise,
    render_point_cloud,
    workspace_camera,
)
from rmpc_jax.perception.synth import DropConfig, make_drop_scene
from rmpc_jax.perception.views import drop_stream, render_view

__all__ = [
    "NOISELESS",
    "Camera",
    "Detection",
    "Detector",
    "DropConfig",
    "SegmentConfig",
    "SensorNoise",
    "drop_stream",
    "load_detector",
    "load_point_cloud",
    "make_drop_scene",
    "match_template",
    "perceive_scene",
    "recompose",
    "recompose_objects",
    "render_point_cloud",
    "render_view",
    "save_point_cloud",
    "segment_cloud",
    "workspace_camera",
    "yaw_error",
    "yaw_period",
]
