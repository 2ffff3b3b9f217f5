"""Synthetic training and evaluation data: library objects dropped onto a table in C MuJoCo.

Each scene seed builds its own MJCF: a table (a box whose top is the plane z = 0) above a
floor, and 4-8 library objects on free joints, spawned above the table without overlap in
a random orientation (mostly near upright or near lying on the side, some tumbling freely),
with randomised friction and mass. The scene is stepped until every object is at rest;
then randomised cameras render point clouds of it (:mod:`rmpc_jax.perception.views`).

Ground truth for every object comes from the settled state: category, planar pose, the
resting orientation (derived from which body axis ends vertical; ``"other"`` where the
object rests in a pose the scene schema cannot express: on a box's end, tilted against a
neighbour, or on top of another object); each rendered view adds its visibility fraction.

Everything is deterministic per seed: training uses seeds in ``TRAIN_SEEDS`` and the
held-out evaluation seeds in ``HELDOUT_SEEDS`` (disjoint).
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

from rmpc_jax import library
from rmpc_jax.scene import HELDOUT_SEED_START, overlap, polygon

# The scene seed policy: training below HELDOUT_SEED_START, evaluation from it (perception
# evaluates on a longer held-out range than the 500 planning scenes of scene.HELDOUT_SEEDS).
TRAIN_SEEDS = range(0, HELDOUT_SEED_START)
HELDOUT_SEEDS = range(HELDOUT_SEED_START, HELDOUT_SEED_START + 100_000)

CATEGORIES: tuple[str, ...] = tuple(library.LIBRARY)
# Ground-truth rest labels of a settled object: the scene's resting orientations
# (library.RESTS, same order) and "other", a pose the scene schema cannot express.
REST_LABELS = (*library.RESTS, "other")

SETTLE_TIMESTEP = 0.004  # physics step (s) of the C MuJoCo drop scenes, not the planning model's
TABLE_HALF = (0.75, 0.6)  # table top half extents (m); the top is the plane z = 0
FLOOR_Z = -0.75


@dataclasses.dataclass(frozen=True)
class DropConfig:
    """Randomisation ranges of the drop scenes.

    Attributes:
      num_objects: inclusive range of N.
      area: (hx, hy) half extents of the area where objects are spawned (m).
      gap: minimum gap between spawned footprints (m).
      drop_height: range of the spawn height above the resting height (m).
      p_upright, p_side: probabilities of spawning near upright / near lying on the side;
        the rest tumble with a uniformly random orientation.
      tilt_deg: standard deviation of the tilt away from the intended rest (degrees).
      friction: range of the sliding friction.
      mass_scale: range of a factor on every library mass.
      settle_time: (min, max) simulated seconds before checking rest / giving up.
      views: camera views rendered per settled scene.
      camera_distance: range of the camera distance to its look-at point (m).
      camera_elevation_deg: range of the camera elevation above the table (degrees).
      hfov_deg: range of the horizontal field of view (degrees).
      resolution: (width, height) of the depth image.
      noise_scale: range of a factor on the sensor's noise parameters.
    """

    num_objects: tuple[int, int] = (4, 8)
    area: tuple[float, float] = (0.32, 0.24)
    gap: float = 0.01
    drop_height: tuple[float, float] = (0.005, 0.08)
    p_upright: float = 0.5
    p_side: float = 0.35
    tilt_deg: float = 6.0
    friction: tuple[float, float] = (0.4, 1.0)
    mass_scale: tuple[float, float] = (0.8, 1.25)
    settle_time: tuple[float, float] = (0.5, 3.0)
    views: int = 1
    camera_distance: tuple[float, float] = (0.8, 1.4)
    camera_elevation_deg: tuple[float, float] = (25.0, 75.0)
    hfov_deg: tuple[float, float] = (55.0, 70.0)
    resolution: tuple[int, int] = (320, 240)
    noise_scale: tuple[float, float] = (0.5, 1.5)


@dataclasses.dataclass(frozen=True)
class ObjectTruth:
    """Ground truth of one settled object.

    Attributes:
      category: library category.
      x, y: body centre on the table (m).
      z: body centre height (m).
      yaw: planar orientation in the scene convention (rad).
      rest: ``"upright"``, ``"side"`` or ``"other"`` (not expressible in a scene).
      on_table: whether it stayed on the table.
      quat: (4,) settled world orientation (w, x, y, z).
    """

    category: str
    x: float
    y: float
    z: float
    yaw: float
    rest: str
    on_table: bool
    quat: tuple[float, float, float, float]


@dataclasses.dataclass(frozen=True)
class DropScene:
    """A settled drop scene (host side).

    Attributes:
      seed: its seed.
      mj_model, mj_data: the C MuJoCo model and its settled data.
      objects: ground truth of each object; object ``k`` is body ``obj{k}``.
      geom_object: (ngeom,) object index of each geom, -1 for table and floor.
      settle_steps: physics steps taken.
    """

    seed: int
    mj_model: mujoco.MjModel
    mj_data: mujoco.MjData
    objects: tuple[ObjectTruth, ...]
    geom_object: np.ndarray
    settle_steps: int


# --------------------------------------------------------------------------- the scene


def _fmt(v) -> str:
    return " ".join(f"{float(x):.9g}" for x in np.ravel(v))


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    ])


def _axis_quat(axis, angle: float) -> np.ndarray:
    axis = np.asarray(axis, np.float64)
    axis = axis / np.linalg.norm(axis)
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])


def rest_rotation(rest: str) -> np.ndarray:
    """(3, 3) rotation of resting orientation ``rest`` before yaw (side: 90 deg about x)."""
    if rest == "side":
        return np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    return np.eye(3)


def classify_rest(
    category: str, rot: np.ndarray, z: float, tol_deg: float = 12.0, tol_z: float = 0.015
) -> tuple[str, float]:
    """Resting orientation and scene yaw of a settled body.

    Args:
      category: library category.
      rot: (3, 3) world rotation of the body.
      z: body centre height above the table (m).
      tol_deg: largest tilt of the vertical axis still counted as resting on a face.
      tol_z: largest deviation from the resting centre height (larger: stacked).

    Returns:
      ``(rest, yaw)``, rest in :data:`REST_LABELS`.
    """
    c = library.LIBRARY[category]
    sx, sy, _ = c.dims
    cos_tol, sin_tol = math.cos(math.radians(tol_deg)), math.sin(math.radians(tol_deg))
    rest = "other"
    if abs(rot[2, 2]) >= cos_tol:
        # Upside down is the same rest for boxes and cans, but not for a bottle.
        rest = "other" if c.shape == "bottle" and rot[2, 2] < 0 else "upright"
    elif abs(rot[2, 2]) <= sin_tol:
        # Lying down. Cans and bottles roll onto a facet of their hull about their axis;
        # boxes lie on a y face ("side") or on an x face, the same only for square boxes.
        on_y = abs(rot[2, 1]) >= cos_tol
        on_x = abs(rot[2, 0]) >= cos_tol
        if c.shape != "box" or on_y or (on_x and abs(sx - sy) < 1e-6):
            rest = "side"
    if rest == "upright":
        yaw = math.atan2(rot[1, 0], rot[0, 0])
    else:
        # Side: the scene's Rz(yaw) Rx(pi/2) sends the body z axis to Rz(yaw) (0, -1, 0).
        yaw = math.atan2(rot[1, 2], rot[0, 2]) + math.pi / 2
    yaw = (yaw + math.pi) % (2 * math.pi) - math.pi
    if rest != "other":
        fp = library.footprint(c.shape, c.dims, rest)
        if abs(z - fp.height / 2) > tol_z:
            rest = "other"
    return rest, yaw


def _object_geom(name: str, category: str, mu: float, mass: float) -> tuple[str, str]:
    c = library.LIBRARY[category]
    inertia = library.inertia_diag(c.shape, c.dims, mass)
    inert = f'<inertial pos="0 0 0" mass="{mass:.6g}" diaginertia="{_fmt(inertia)}"/>'
    if c.shape == "box":
        asset = ""
        geom = f'type="box" size="{_fmt(np.array(c.dims) / 2)}"'
    else:
        asset = f'<mesh name="{name}_mesh" vertex="{_fmt(library.mesh_vertices(category))}"/>\n'
        geom = f'type="mesh" mesh="{name}_mesh"'
    body = (
        f'<freejoint name="{name}_free"/>{inert}'
        f'<geom name="{name}_geom" {geom} friction="{mu:.4g} 0.005 0.0001" condim="4"/>'
    )
    return asset, body


def _spawn(rng: np.random.Generator, cfg: DropConfig):
    """Categories, spawn positions and orientations, without footprint overlap."""
    n = int(rng.integers(cfg.num_objects[0], cfg.num_objects[1] + 1))
    spawned, polys = [], []
    for _ in range(40 * n):
        if len(spawned) == n:
            break
        cat = CATEGORIES[int(rng.integers(len(CATEGORIES)))]
        c = library.LIBRARY[cat]
        u = rng.random()
        mode = "upright" if u < cfg.p_upright else "side" if u < cfg.p_upright + cfg.p_side else "tumble"
        yaw = float(rng.uniform(-np.pi, np.pi))
        x = float(rng.uniform(-cfg.area[0], cfg.area[0]))
        y = float(rng.uniform(-cfg.area[1], cfg.area[1]))
        if mode == "tumble":
            # A bounding disc, because the final footprint is unknown.
            r = 0.5 * float(np.linalg.norm(c.dims))
            fp = library.Footprint("disc", (r, r), max(c.dims))
            q = rng.standard_normal(4)
            q /= np.linalg.norm(q)
        else:
            fp = library.footprint(c.shape, c.dims, mode)
            tilt_axis = np.array([*rng.standard_normal(2), 0.0])
            tilt = math.radians(cfg.tilt_deg) * float(rng.standard_normal())
            q_rest = _axis_quat([1, 0, 0], math.pi / 2) if mode == "side" else np.array([1.0, 0, 0, 0])
            q = _quat_mul(_axis_quat([0, 0, 1], yaw), _quat_mul(_axis_quat(tilt_axis, tilt), q_rest))
        poly = polygon(x, y, yaw, fp)
        if any(overlap(poly, p, cfg.gap) for p in polys):
            continue
        z = (max(c.dims) / 2 if mode == "tumble" else fp.height / 2) + float(
            rng.uniform(*cfg.drop_height)
        )
        spawned.append((cat, np.array([x, y, z]), q))
        polys.append(poly)
    return spawned


def make_drop_scene(seed: int, config: DropConfig = DropConfig()) -> DropScene:
    """Drop random library objects onto the table and let them settle.

    Args:
      seed: the scene seed (training: ``TRAIN_SEEDS``; evaluation: ``HELDOUT_SEEDS``).
      config: randomisation ranges.

    Returns:
      The settled :class:`DropScene`.
    """
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0]))
    spawned = _spawn(rng, config)
    assets, bodies = [], []
    for k, (cat, pos, q) in enumerate(spawned):
        mu = float(rng.uniform(*config.friction))
        mass = library.LIBRARY[cat].mass * float(rng.uniform(*config.mass_scale))
        a, b = _object_geom(f"obj{k}", cat, mu, mass)
        assets.append(a)
        bodies.append(f'<body name="obj{k}" pos="{_fmt(pos)}" quat="{_fmt(q)}">{b}</body>\n')
    tx, ty = TABLE_HALF
    xml = (
        '<mujoco model="drop_scene">\n'
        f'<option timestep="{SETTLE_TIMESTEP}" integrator="implicitfast" solver="Newton" '
        'iterations="30" cone="elliptic"/>\n'
        "<asset>\n" + "".join(assets) + "</asset>\n<worldbody>\n"
        f'<geom name="floor" type="plane" pos="0 0 {FLOOR_Z}" size="3 3 0.1"/>\n'
        f'<geom name="table" type="box" pos="0 0 -0.02" size="{tx} {ty} 0.02" '
        'friction="0.8 0.005 0.0001"/>\n' + "".join(bodies) + "</worldbody>\n</mujoco>\n"
    )
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    chunk = 25
    steps = 0
    t_min, t_max = config.settle_time
    while steps * SETTLE_TIMESTEP < t_max:
        mujoco.mj_step(m, d, nstep=chunk)
        steps += chunk
        if steps * SETTLE_TIMESTEP >= t_min and np.max(np.abs(d.qvel), initial=0.0) < 0.01:
            break
    mujoco.mj_forward(m, d)
    objects = []
    for k, (cat, _, _) in enumerate(spawned):
        bid = m.body(f"obj{k}").id
        pos = d.xpos[bid]
        rot = d.xmat[bid].reshape(3, 3)
        rest, yaw = classify_rest(cat, rot, float(pos[2]))
        on_table = bool(pos[2] > 0 and abs(pos[0]) < tx and abs(pos[1]) < ty)
        objects.append(
            ObjectTruth(cat, float(pos[0]), float(pos[1]), float(pos[2]), yaw,
                        rest if on_table else "other", on_table, tuple(map(float, d.xquat[bid])))
        )
    geom_object = np.full(m.ngeom, -1, np.int32)
    for k in range(len(spawned)):
        geom_object[m.geom(f"obj{k}_geom").id] = k
    return DropScene(int(seed), m, d, tuple(objects), geom_object, steps)
