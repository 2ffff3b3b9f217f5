"""A simulated pinhole depth camera: ray casting in C MuJoCo and a noise model.

The camera casts one ray per pixel with :func:`mujoco.mj_multiRay` (no OpenGL), so
occlusion comes out of the geometry. :class:`SensorNoise` then corrupts the ideal depth
the way structured-light and time-of-flight sensors do:

* Gaussian depth noise whose standard deviation grows with depth,
  ``sigma(z) = sigma0 + sigma2 * (z - 0.4)^2`` (the axial model of Nguyen et al., 2012,
  for the Kinect);
* missing returns at grazing incidence: a return is dropped with a probability that
  ramps from 0 at ``|cos(incidence)| = grazing_hi`` to 1 at ``grazing_lo``, plus a small
  uniform dropout;
* quantisation of the depth to ``quantum`` (1 mm: a uint16 millimetre depth image).

Conventions: the camera frame is OpenCV's (x right, y down, z forward), ``rotation`` maps
camera-frame vectors to the world, and depth is the camera-frame z of a hit.
"""

from __future__ import annotations

import dataclasses
import functools

import mujoco
import numpy as np

MAX_RANGE = 6.0  # m; rays that hit nothing closer than this return nothing


@dataclasses.dataclass(frozen=True)
class Camera:
    """A pinhole depth camera.

    Attributes:
      position: (3,) optical centre in the world frame (m).
      rotation: (3, 3) world-from-camera rotation; columns are the camera x (right),
        y (down) and z (viewing direction) axes in the world.
      fx, fy: focal lengths (pixels).
      cx, cy: principal point (pixels).
      width, height: resolution (pixels).
    """

    position: np.ndarray
    rotation: np.ndarray
    fx: float = 250.0
    fy: float = 250.0
    cx: float = 160.0
    cy: float = 120.0
    width: int = 320
    height: int = 240

    def __post_init__(self):
        pos = np.asarray(self.position, np.float64)
        rot = np.asarray(self.rotation, np.float64)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise ValueError(f"camera.position: expected 3 finite numbers, got {self.position!r}")
        if rot.shape != (3, 3) or not np.allclose(rot.T @ rot, np.eye(3), atol=1e-6):
            raise ValueError("camera.rotation: expected a (3, 3) rotation matrix")
        for name in ("fx", "fy", "width", "height"):
            if not getattr(self, name) > 0:
                raise ValueError(f"camera.{name}: must be positive, got {getattr(self, name)}")
        object.__setattr__(self, "position", pos)
        object.__setattr__(self, "rotation", rot)

    @classmethod
    def look_at(
        cls,
        position,
        target,
        up=(0.0, 0.0, 1.0),
        width: int = 320,
        height: int = 240,
        hfov_deg: float = 65.0,
        roll: float = 0.0,
    ) -> Camera:
        """A camera at ``position`` looking at ``target`` with square pixels.

        Args:
          position: (3,) camera centre (m).
          target: (3,) point on the optical axis (m).
          up: (3,) world direction that appears up in the image.
          width: horizontal resolution (pixels).
          height: vertical resolution (pixels).
          hfov_deg: horizontal field of view (degrees).
          roll: rotation about the optical axis (rad).
        """
        pos = np.asarray(position, np.float64)
        fwd = np.asarray(target, np.float64) - pos
        if np.linalg.norm(fwd) < 1e-9:
            raise ValueError("camera.target: must differ from camera.position")
        fwd /= np.linalg.norm(fwd)
        right = np.cross(fwd, np.asarray(up, np.float64))
        if np.linalg.norm(right) < 1e-6:  # looking straight along `up`: pick any right
            right = np.cross(fwd, [1.0, 0.0, 0.0] if abs(fwd[0]) < 0.9 else [0.0, 1.0, 0.0])
        right /= np.linalg.norm(right)
        down = np.cross(fwd, right)
        c, s = np.cos(roll), np.sin(roll)
        right, down = c * right + s * down, -s * right + c * down
        f = width / 2 / np.tan(np.deg2rad(hfov_deg) / 2)
        return cls(pos, np.stack([right, down, fwd], axis=1), f, f, width / 2, height / 2,
                   width, height)

    def pixel_rays(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Unit world-frame directions (K, 3) through pixel coordinates ``u``, ``v`` (K,).

        Pixel ``(i, j)`` spans ``[i, i + 1) x [j, j + 1)``; coordinates outside the image
        are allowed (rays just beyond its border).
        """
        d = np.stack([(u - self.cx) / self.fx, (v - self.cy) / self.fy, np.ones_like(u)], axis=1)
        d /= np.sqrt(np.einsum("ij,ij->i", d, d))[:, None]
        return _rotate(d, self.rotation)

    @functools.cached_property
    def rays(self) -> np.ndarray:
        """Unit ray directions (H * W, 3) in the world frame, row-major over pixels (cached)."""
        v, u = np.divmod(np.arange(self.height * self.width), self.width)
        out = self.pixel_rays(u + 0.5, v + 0.5)
        out.flags.writeable = False
        return out

    @functools.cached_property
    def ray_depth(self) -> np.ndarray:
        """Camera-frame z of each unit ray (H * W,): depth = distance * ray_depth (cached)."""
        out = self.rays @ self.rotation[:, 2]
        out.flags.writeable = False
        return out

    def world_to_camera(self, points: np.ndarray) -> np.ndarray:
        """Points (P, 3) from the world into the camera frame."""
        return _rotate(np.asarray(points) - self.position, self.rotation.T)

    def camera_to_world(self, points: np.ndarray) -> np.ndarray:
        """Points (P, 3) from the camera frame into the world, in their own float type."""
        pts = np.asarray(points)
        dtype = pts.dtype if np.issubdtype(pts.dtype, np.floating) else np.float64
        return _rotate(pts.astype(dtype, copy=False), self.rotation) + self.position.astype(dtype)

    def sees(self, points: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Which world points (P, 3) project inside the image, ignoring occlusion (P,) bool.

        ``margin`` (a fraction of the half-width and half-height) shrinks the image on every
        side; a point behind the camera is never seen.
        """
        c = self.world_to_camera(np.asarray(points, np.float64))
        z = c[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.fx * c[:, 0] / z
            v = self.fy * c[:, 1] / z
        half_u, half_v = (1.0 - margin) * self.width / 2, (1.0 - margin) * self.height / 2
        return (z > 0) & (np.abs(u + self.cx - self.width / 2) <= half_u) & (
            np.abs(v + self.cy - self.height / 2) <= half_v
        )


TABLE_VIEW = (0.0, -0.9, 1.2)  # m: the perception camera's offset from the workspace centre
VIEW_MARGIN = 0.05  # fraction of the image kept clear round a workspace's corners


def workspace_camera(x: tuple[float, float], y: tuple[float, float]) -> Camera:
    """The closed loop's perception camera for the workspace ``x`` by ``y`` (m, on z = 0).

    It looks at the workspace centre from :data:`TABLE_VIEW` (0.9 m in front of it, 1.2 m
    up; 320 x 240 pixels, 65 deg wide), which sees the pusher's 1.2 m x 0.9 m table whole. For
    a workspace whose corners do not all fall inside the image with :data:`VIEW_MARGIN` to
    spare (the car's 2 m x 2 m floor), the camera backs off along the same line of sight by
    the least factor ``s > 1`` at which they do, and its resolution grows by ``s`` so that
    an object keeps about the pixels it has at the table's distance.

    Raises:
      ValueError: an empty or non-finite workspace.
    """
    x0, x1 = (float(v) for v in x)
    y0, y1 = (float(v) for v in y)
    if not (np.all(np.isfinite([x0, x1, y0, y1])) and x1 > x0 and y1 > y0):
        raise ValueError(f"workspace: expected finite ranges low < high, got x={x}, y={y}")
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2, 0.0])
    corners = np.array([[a, b, 0.0] for a in (x0, x1) for b in (y0, y1)])

    def camera(s: float) -> Camera:
        size = (320, 240) if s == 1.0 else (int(np.ceil(320 * s)), int(np.ceil(240 * s)))
        return Camera.look_at(centre + s * np.asarray(TABLE_VIEW), centre, width=size[0],
                              height=size[1])  # fmt: skip

    if camera(1.0).sees(corners, VIEW_MARGIN).all():
        return camera(1.0)
    lo, hi = 1.0, 2.0
    while not camera(hi).sees(corners, VIEW_MARGIN).all():
        lo, hi = hi, 2.0 * hi
        if hi > 64.0:
            raise ValueError(f"workspace: too large for one camera, x={x}, y={y}")
    for _ in range(30):  # bisection to ~1e-9 of the factor
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if camera(mid).sees(corners, VIEW_MARGIN).all() else (mid, hi)
    return camera(hi)


def _rotate(points: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """``points @ rot.T`` for (P, 3) points, as three column updates.

    A (P, 3) x (3, 3) product is far slower through BLAS than through broadcasting on a
    small, busy CPU (measured 35 ms vs 6 ms for 77k points on the 2-core machine).
    """
    rot = rot.astype(points.dtype, copy=False)
    return points[:, 0:1] * rot[:, 0] + points[:, 1:2] * rot[:, 1] + points[:, 2:3] * rot[:, 2]


@dataclasses.dataclass(frozen=True)
class SensorNoise:
    """Depth-sensor corruption (see the module docstring); all zeros is a perfect sensor.

    Attributes:
      sigma0: depth noise standard deviation at 0.4 m (m).
      sigma2: growth of the standard deviation with ``(z - 0.4)^2`` (1/m).
      grazing_lo: returns with ``|cos(incidence)|`` below this are always missing.
      grazing_hi: returns above this are never dropped for their angle.
      dropout: probability that any return is missing.
      quantum: depth quantisation step (m); 0 disables it.
    """

    sigma0: float = 0.0012
    sigma2: float = 0.0019
    grazing_lo: float = 0.08
    grazing_hi: float = 0.25
    dropout: float = 0.01
    quantum: float = 0.001

    def depth_sigma(self, z):
        """Standard deviation of the depth noise at depth ``z`` (m), any shape."""
        return self.sigma0 + self.sigma2 * (z - 0.4) ** 2

    @property
    def is_noiseless(self) -> bool:
        """Whether this sensor model changes nothing."""
        return (
            self.sigma0 == 0 and self.sigma2 == 0 and self.dropout == 0 and self.quantum == 0
            and self.grazing_lo <= 0 and self.grazing_hi <= 0
        )


NOISELESS = SensorNoise(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@dataclasses.dataclass(frozen=True)
class DepthImage:
    """The ideal depth image of one render, before noise.

    Attributes:
      depth: (H, W) camera-frame depth of each pixel's hit (m); ``inf`` where nothing is hit.
      geomid: (H, W) id of the geom hit, -1 where nothing is hit.
      cos_incidence: (H, W) ``|cos|`` of the angle between the ray and the surface normal.
    """

    depth: np.ndarray
    geomid: np.ndarray
    cos_incidence: np.ndarray


def cast_rays(
    mj_model: mujoco.MjModel,
    mj_data: mujoco.MjData,
    origin: np.ndarray,
    dirs: np.ndarray,
    geomgroup=None,
    exclude_body: int = -1,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cast rays (K, 3) from one point with ``mj_multiRay``.

    Returns:
      distance (K,) (``-1``: no hit), geom id (K,) (``-1``: no hit) and the unit surface
      normal (K, 3) at each hit.
    """
    k = len(dirs)
    gid = np.full(k, -1, np.int32)
    dist = np.full(k, -1.0)
    normal = np.zeros(3 * k)
    group = None if geomgroup is None else np.asarray(geomgroup, np.uint8)
    if k:
        mujoco.mj_multiRay(
            mj_model, mj_data, np.asarray(origin, np.float64),
            np.ascontiguousarray(dirs, np.float64).ravel(), group, 1, int(exclude_body), gid,
            dist, normal, k, MAX_RANGE,
        )
    return dist, gid, normal.reshape(k, 3)


def cast_depth(
    mj_model: mujoco.MjModel,
    mj_data: mujoco.MjData,
    camera: Camera,
    geomgroup=None,
    exclude_body: int = -1,
) -> DepthImage:
    """Cast one ray per pixel against the current geom poses.

    Args:
      mj_model: a C MuJoCo model.
      mj_data: its data, geom poses up to date (after ``mj_forward`` or ``mj_kinematics``).
      camera: the camera.
      geomgroup: (6,) flags of the geom groups that return light, or ``None`` for all.
      exclude_body: a body id whose geoms are invisible (the robot), or -1.

    Returns:
      The ideal :class:`DepthImage`.
    """
    dist, gid, normal = cast_rays(mj_model, mj_data, camera.position, camera.rays, geomgroup,
                                  exclude_body)
    hit = (gid >= 0) & (dist >= 0)
    depth = np.where(hit, dist * camera.ray_depth, np.inf)
    cos = np.where(hit, np.abs(np.einsum("ij,ij->i", normal, camera.rays)), 0.0)
    shape = (camera.height, camera.width)
    return DepthImage(depth.reshape(shape), np.where(hit, gid, -1).reshape(shape),
                      cos.reshape(shape))


def corrupt_depth(
    image: DepthImage, noise: SensorNoise, rng: np.random.Generator | None
) -> np.ndarray:
    """Apply the sensor model to an ideal depth image.

    Args:
      image: the ideal render.
      noise: the sensor model.
      rng: the random generator (may be ``None`` only for a noiseless sensor).

    Returns:
      (H, W) measured depth (m), ``nan`` for missing returns.
    """
    z = np.where(np.isfinite(image.depth), image.depth, np.nan)
    if noise.is_noiseless:
        return z
    if rng is None:
        raise ValueError("rng: a numpy Generator is required when the sensor is noisy")
    valid = np.isfinite(z)
    cos = image.cos_incidence
    span = max(noise.grazing_hi - noise.grazing_lo, 1e-9)
    p_drop = np.clip((noise.grazing_hi - cos) / span, 0.0, 1.0)
    p_drop = 1.0 - (1.0 - p_drop) * (1.0 - noise.dropout)
    keep = valid & (rng.random(z.shape) >= p_drop)
    sigma = noise.depth_sigma(np.nan_to_num(z))
    z = z + sigma * rng.standard_normal(z.shape)
    if noise.quantum > 0:
        z = np.round(z / noise.quantum) * noise.quantum
    return np.where(keep & (z > 0), z, np.nan)


def depth_to_points(depth: np.ndarray, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """Back-project a depth image to world points.

    Args:
      depth: (H, W) depth (m), ``nan`` or ``inf`` where missing.
      camera: the camera that took it.

    Returns:
      points (P, 3) float32 in the world frame, and their flat pixel indices (P,).
    """
    flat = depth.reshape(-1)
    idx = np.flatnonzero(np.isfinite(flat))
    dist = flat[idx] / camera.ray_depth[idx]  # along the unit ray
    points = camera.position + dist[:, None] * camera.rays[idx]
    return points.astype(np.float32), idx


def render_point_cloud(
    mj_model: mujoco.MjModel,
    mj_data: mujoco.MjData,
    camera: Camera,
    rng: np.random.Generator | None,
    noise: SensorNoise = SensorNoise(),
    geomgroup=None,
    exclude_body: int = -1,
) -> np.ndarray:
    """The camera's point cloud of the world in its current state.

    Args:
      mj_model: a C MuJoCo model.
      mj_data: its data, geom poses up to date (e.g. after ``mj_forward``).
      camera: the camera.
      rng: numpy random generator for the noise (``None`` allowed only for ``NOISELESS``).
      noise: the sensor model.
      geomgroup: (6,) visible geom groups, or ``None`` for all.
      exclude_body: body id to leave out of the render (the robot), or -1.

    Returns:
      (P, 3) float32 world-frame points of the valid returns.
    """
    image = cast_depth(mj_model, mj_data, camera, geomgroup, exclude_body)
    points, _ = depth_to_points(corrupt_depth(image, noise, rng), camera)
    return points
