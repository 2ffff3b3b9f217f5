"""Rendered views of the synthetic drop scenes (:mod:`rmpc_jax.perception.synth`).

Each view of a settled drop scene comes from a randomised camera (distance, elevation,
azimuth, look-at point, field of view, roll) and noise level, deterministic per
``(seed, view)``; :func:`render_view` returns the noisy cloud with each point's object and
each object's visibility fraction (pixels that see it divided by the pixels that would see
it with every other object removed). :func:`drop_stream` streams the views of consecutive
seeds.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator

import mujoco
import numpy as np

from rmpc_jax.perception import sensor
from rmpc_jax.perception.synth import DropConfig, DropScene, ObjectTruth, make_drop_scene


@dataclasses.dataclass(frozen=True)
class SynthSample:
    """One rendered view of a drop scene.

    Attributes:
      seed: scene seed.
      view: view index within the scene.
      points: (P, 3) float32 world-frame cloud.
      point_object: (P,) int16 object index of each point, -1 for table and floor.
      camera: the camera.
      objects: ground truth of each object.
      visibility: (N,) visible fraction of each object (0 when out of view).
      pixels: (N,) pixels that see each object in the ideal render.
    """

    seed: int
    view: int
    points: np.ndarray
    point_object: np.ndarray
    camera: sensor.Camera
    objects: tuple[ObjectTruth, ...]
    visibility: np.ndarray
    pixels: np.ndarray


def random_camera(rng: np.random.Generator, config: DropConfig = DropConfig()) -> sensor.Camera:
    """A camera looking down at the spawn area from a random pose."""
    dist = rng.uniform(*config.camera_distance)
    elev = np.deg2rad(rng.uniform(*config.camera_elevation_deg))
    az = rng.uniform(-np.pi, np.pi)
    target = np.array([*rng.uniform(-0.1, 0.1, 2), rng.uniform(0.0, 0.08)])
    pos = target + dist * np.array([np.cos(elev) * np.cos(az), np.cos(elev) * np.sin(az), np.sin(elev)])
    w, h = config.resolution
    return sensor.Camera.look_at(
        pos, target, width=w, height=h, hfov_deg=float(rng.uniform(*config.hfov_deg)),
        roll=float(rng.normal(0.0, 0.05)),
    )


def random_noise(rng: np.random.Generator, config: DropConfig = DropConfig()) -> sensor.SensorNoise:
    """The default sensor model with its noise scaled by a random factor."""
    base = sensor.SensorNoise()
    s = float(rng.uniform(*config.noise_scale))
    return dataclasses.replace(base, sigma0=base.sigma0 * s, sigma2=base.sigma2 * s)


def visibility(
    scene: DropScene, camera: sensor.Camera, image: sensor.DepthImage
) -> tuple[np.ndarray, np.ndarray]:
    """Visible fraction and visible pixel count of every object in an ideal render.

    The unoccluded, untruncated pixel count of object ``k`` comes from re-casting the rays
    of its projected bounding box, beyond the image border too, with every other geom
    made invisible (alpha 0): objects cut by the image border count as partly hidden.

    Returns:
      visibility (N,) in [0, 1], pixels (N,) visible pixel counts.
    """
    m, d = scene.mj_model, scene.mj_data
    n = len(scene.objects)
    obj_of_pixel = np.where(image.geomid >= 0, scene.geom_object[np.maximum(image.geomid, 0)], -1)
    seen = np.bincount(obj_of_pixel.ravel() + 1, minlength=n + 1)[1:]
    vis = np.zeros(n)
    alpha = m.geom_rgba[:, 3].copy()
    try:
        for k in range(n):
            gid = m.geom(f"obj{k}_geom").id
            pc = camera.world_to_camera(_geom_corners(m, d, gid))
            if np.any(pc[:, 2] <= 1e-3):
                continue  # reaches behind the camera: not a meaningful projection
            u = camera.fx * pc[:, 0] / pc[:, 2] + camera.cx
            v = camera.fy * pc[:, 1] / pc[:, 2] + camera.cy
            uu, vv = np.meshgrid(np.arange(np.floor(u.min()), np.ceil(u.max())) + 0.5,
                                 np.arange(np.floor(v.min()), np.ceil(v.max())) + 0.5)
            m.geom_rgba[:, 3] = 0.0
            m.geom_rgba[gid, 3] = 1.0
            _, hit, _ = sensor.cast_rays(m, d, camera.position,
                                         camera.pixel_rays(uu.ravel(), vv.ravel()))
            full = int(np.sum(hit == gid))
            vis[k] = seen[k] / full if full else 0.0
    finally:
        m.geom_rgba[:, 3] = alpha
    return np.clip(vis, 0.0, 1.0), seen


def _geom_corners(m: mujoco.MjModel, d: mujoco.MjData, gid: int) -> np.ndarray:
    """(8, 3) world corners of a geom's local bounding box."""
    centre, half = m.geom_aabb[gid, :3], m.geom_aabb[gid, 3:]
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    local = centre + signs * half
    return local @ d.geom_xmat[gid].reshape(3, 3).T + d.geom_xpos[gid]


def render_view(
    scene: DropScene, view: int, config: DropConfig = DropConfig(), with_visibility: bool = True
) -> SynthSample:
    """Render view ``view`` of a settled scene from its randomised camera.

    Args:
      scene: the settled scene.
      view: view index (the camera and noise are deterministic per ``(seed, view)``).
      config: randomisation ranges.
      with_visibility: compute visibility fractions (costs extra rays).
    """
    rng = np.random.default_rng(np.random.SeedSequence([scene.seed, 1, int(view)]))
    camera = random_camera(rng, config)
    noise = random_noise(rng, config)
    image = sensor.cast_depth(scene.mj_model, scene.mj_data, camera)
    depth = sensor.corrupt_depth(image, noise, rng)
    points, pix = sensor.depth_to_points(depth, camera)
    gid = image.geomid.reshape(-1)[pix]
    point_object = np.where(gid >= 0, scene.geom_object[np.maximum(gid, 0)], -1).astype(np.int16)
    if with_visibility:
        vis, seen = visibility(scene, camera, image)
    else:
        n = len(scene.objects)
        seen = np.bincount(point_object.astype(np.int64) + 1, minlength=n + 1)[1:]
        vis = np.full(n, np.nan)
    return SynthSample(scene.seed, int(view), points, point_object, camera, scene.objects, vis,
                       np.asarray(seen))


def drop_stream(
    seed_start: int,
    config: DropConfig = DropConfig(),
    with_visibility: bool = True,
    num_scenes: int | None = None,
) -> Iterator[SynthSample]:
    """Stream rendered drop scenes: seeds ``seed_start, seed_start + 1, ...``.

    Args:
      seed_start: first scene seed.
      config: randomisation ranges (``config.views`` samples per scene).
      with_visibility: compute visibility fractions.
      num_scenes: stop after this many scenes (``None``: unbounded).

    Yields:
      :class:`SynthSample`, deterministic per seed.
    """
    i = 0
    while num_scenes is None or i < num_scenes:
        scene = make_drop_scene(seed_start + i, config)
        for v in range(config.views):
            yield render_view(scene, v, config, with_visibility)
        i += 1
