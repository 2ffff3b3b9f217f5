"""Scene schema (JSON version 1), validation, random scenes, MJCF and MJX compilation.

This module is the host-side half of the pipeline: everything that parses, checks,
builds MJCF or touches ``mujoco.MjModel`` / ``mjx.put_model`` lives here, so that the
jitted code in :mod:`rmpc_jax.rollout` only ever sees arrays.

Schema (units: metres, radians, kilograms)::

    {
      "version": 1,
      "workspace": {"x": [-1.0, 1.0], "y": [-1.0, 1.0]},
      "robot": {"kind": "pusher", "x": -0.8, "y": 0.0, "yaw": 0.0},
      "objects": [
        {"category": "cracker_box", "x": 0.0, "y": 0.0, "yaw": 0.3},
        {"category": "box", "size": [0.1, 0.06, 0.12], "x": 0.4, "y": 0.3, "yaw": 0.0,
         "mass": 0.2}
      ],
      "target": 0,
      "goal": {"x": 0.6, "y": 0.4, "tolerance": 0.05}
    }

Optional object fields: ``size`` (required for the generic ``box``/``cylinder``/``sphere``),
``mass``, ``friction``, ``rest`` (``"upright"`` or ``"side"``) and ``collision``
(``"footprint"``, the default MJX-friendly collision prism, or ``"primitive"``, the
object's exact primitive, which MJX may not be able to collide).

Physics design of the planning model (MJX-friendly):

* Each object has planar joints (slide x, slide y, hinge z) and 5 DoF in the paper's
  sense: its SE(2) pose plus its discrete resting orientation. There is no floor contact
  to solve; table friction is joint ``frictionloss`` (Coulomb: ``mu m g`` on the slides,
  ``mu m g * 0.6 r`` on the hinge), so a pushed object stops when the push stops.
* Collision geoms are footprint prisms inside one horizontal slab (boxes, and vertical
  capsules for discs) and contacts are explicit ``<pair>`` elements: robot-object and
  object-object. Visual geoms never collide.
* ``qpos`` holds world poses directly. The compiled template model has every body at the
  origin and the pose only in ``qpos``, so scenes of one template differ only in ``qpos``
  and a few model values, and reuse the same compiled MJX functions.
* Solver: Newton with 6 iterations and 10 line-search iterations. Measured on a sliding
  push against a 100-iteration solve: 6 iterations agree to 1e-16, 4 drift by 1.8 mm,
  3 by 5.6 mm and 2 by 16 cm; ``tests/test_scene.py`` keeps the 1 mm bound.
  Fewer than 10 line-search iterations leave the joint-friction constraint unconverged: a released object keeps creeping by ~1 cm/s (measured with 4-8).
"""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from rmpc_jax import library
from rmpc_jax._mjx import mjx
from rmpc_jax.robots import CONTACT_HALF_HEIGHT, CONTACT_Z, get_robot

SCHEMA_VERSION = 1
TIMESTEP = 0.02  # physics step (s)
SOLVER_ITERATIONS = 6
LS_ITERATIONS = 10
GRAVITY = 9.81
CONTACT_SOLREF = "0.04 1"  # time constant = 2 * TIMESTEP, the stable minimum
OVERLAP_MARGIN = 0.0  # objects may touch but not interpenetrate in a valid scene

# Seeds: development and tuning use [0, HELDOUT_SEED_START); the held-out evaluation
# uses HELDOUT_SEED_START + i for i in [0, 500).
DEV_SEEDS = range(0, 1_000_000)
HELDOUT_SEED_START = 1_000_000
HELDOUT_SEEDS = range(HELDOUT_SEED_START, HELDOUT_SEED_START + 500)

_OBJECT_KEYS = {"category", "x", "y", "yaw", "size", "mass", "friction", "rest", "collision"}
_TOP_KEYS = {"version", "workspace", "robot", "objects", "target", "goal"}


# --------------------------------------------------------------------------- schema


@dataclasses.dataclass(frozen=True)
class Workspace:
    """Axis-aligned table area: ``x = (lo, hi)``, ``y = (lo, hi)`` in metres."""

    x: tuple[float, float] = (-1.0, 1.0)
    y: tuple[float, float] = (-1.0, 1.0)


@dataclasses.dataclass(frozen=True)
class Robot:
    """The robot: its kind, initial planar pose and optional parameter overrides."""

    kind: str = "pusher"
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    params: tuple[tuple[str, float], ...] = ()

    def kind_cls(self):
        """The robot-kind class from :mod:`rmpc_jax.robots`."""
        return get_robot(self.kind)

    def resolved_params(self):
        """The kind's parameter dataclass with overrides applied."""
        return self.kind_cls().Params(**dict(self.params))


@dataclasses.dataclass(frozen=True)
class Object:
    """One object on the table."""

    category: str
    x: float
    y: float
    yaw: float = 0.0
    size: tuple[float, ...] | None = None
    mass: float | None = None
    friction: float | None = None
    rest: str = "upright"
    collision: str = "footprint"

    @property
    def shape_dims(self) -> tuple[str, tuple]:
        """``(shape, dims)`` from the library or the generic ``size``."""
        return library.resolve_dims(self.category, self.size)

    @property
    def footprint(self) -> library.Footprint:
        """The object's planar footprint in its resting orientation."""
        shape, dims = self.shape_dims
        return library.footprint(shape, dims, self.rest)

    @property
    def resolved_mass(self) -> float:
        """Mass override, library mass, or generic density times volume."""
        if self.mass is not None:
            return float(self.mass)
        if self.category in library.LIBRARY:
            return library.LIBRARY[self.category].mass
        shape, (sx, sy, sz) = self.shape_dims
        vol = {"box": sx * sy * sz, "can": math.pi * sx * sx / 4 * sz}.get(
            shape, math.pi * sx**3 / 6
        )
        return library.GENERIC_DENSITY * vol

    @property
    def resolved_friction(self) -> float:
        """Friction override or library friction."""
        if self.friction is not None:
            return float(self.friction)
        c = library.LIBRARY.get(self.category)
        return c.friction if c else 0.5


@dataclasses.dataclass(frozen=True)
class Goal:
    """Goal position of the target's centre and the success tolerance (m)."""

    x: float
    y: float
    tolerance: float = 0.05


@dataclasses.dataclass(frozen=True)
class Scene:
    """A version-1 scene. Construct with :meth:`from_dict`/:meth:`from_json` to validate."""

    workspace: Workspace
    robot: Robot
    objects: tuple[Object, ...]
    target: int
    goal: Goal
    version: int = SCHEMA_VERSION

    # ---------------------------------------------------------------- (de)serialisation
    @classmethod
    def from_json(cls, text: str) -> Scene:
        """Parse and validate a JSON string; raises ``ValueError`` naming the field."""
        try:
            raw = json.loads(text)
        except json.JSONDecodeError as e:
            raise ValueError(f"scene: malformed JSON: {e}") from None
        return cls.from_dict(raw)

    @classmethod
    def from_dict(cls, raw: Any) -> Scene:
        """Build from a parsed JSON object and validate it."""
        scene = _parse(raw)
        scene.validate()
        return scene

    def to_dict(self) -> dict:
        """The JSON-ready dict (inverse of :meth:`from_dict`)."""
        robot = {"kind": self.robot.kind, "x": self.robot.x, "y": self.robot.y, "yaw": self.robot.yaw}
        robot.update(dict(self.robot.params))
        objs = []
        for o in self.objects:
            d: dict[str, Any] = {"category": o.category, "x": o.x, "y": o.y, "yaw": o.yaw}
            if o.size is not None:
                d["size"] = list(o.size)
            if o.mass is not None:
                d["mass"] = o.mass
            if o.friction is not None:
                d["friction"] = o.friction
            if o.rest != "upright":
                d["rest"] = o.rest
            if o.collision != "footprint":
                d["collision"] = o.collision
            objs.append(d)
        return {
            "version": self.version,
            "workspace": {"x": list(self.workspace.x), "y": list(self.workspace.y)},
            "robot": robot,
            "objects": objs,
            "target": self.target,
            "goal": {"x": self.goal.x, "y": self.goal.y, "tolerance": self.goal.tolerance},
        }

    def to_json(self, indent: int | None = 2) -> str:
        """Serialise to JSON; ``Scene.from_json(s.to_json()) == s`` exactly."""
        return json.dumps(self.to_dict(), indent=indent)

    # ---------------------------------------------------------------- checks
    def validate(self) -> None:
        """Check geometry and MJX compatibility; raises ``ValueError`` naming the field."""
        ws = self.workspace
        n = len(self.objects)
        if n == 0:
            raise ValueError("scene.objects: at least one object (the target) is required")
        if not 0 <= self.target < n:
            raise ValueError(f"scene.target: index {self.target} out of range for {n} objects")
        polys = [_polygon(o.x, o.y, o.yaw, o.footprint) for o in self.objects]
        for i, (o, poly) in enumerate(zip(self.objects, polys)):
            if not _inside(poly, ws):
                raise ValueError(f"scene.objects[{i}]: footprint lies outside the workspace")
        for i in range(n):
            for j in range(i + 1, n):
                if _overlap(polys[i], polys[j], OVERLAP_MARGIN):
                    raise ValueError(f"scene.objects[{i}]: overlaps scene.objects[{j}]")
        rk = self.robot.kind_cls()
        rp = self.robot.resolved_params()
        rpoly = _box_polygon(self.robot.x, self.robot.y, self.robot.yaw, rk.half_extents(rp))
        if not _inside(rpoly, ws):
            raise ValueError("scene.robot: footprint lies outside the workspace")
        for i, poly in enumerate(polys):
            if _overlap(rpoly, poly, 0.0):
                raise ValueError(f"scene.robot: overlaps scene.objects[{i}]")
        g = self.goal
        if not (ws.x[0] <= g.x <= ws.x[1] and ws.y[0] <= g.y <= ws.y[1]):
            raise ValueError(f"scene.goal: ({g.x}, {g.y}) lies outside the workspace")
        _check_mjx_pairs(self)

    # ---------------------------------------------------------------- MJCF
    def to_mjcf(self, world: str = "planar", visual: bool = True, posed: bool = True) -> str:
        """MJCF string of the scene (loads in C MuJoCo and ``python -m mujoco.viewer``).

        Args:
          world: ``"planar"`` (objects on planar joints, footprint contacts: the MJX
            planning model) or ``"free"`` (objects on free joints standing on a floor
            with their full 3D shapes: a C MuJoCo world in which objects can tip).
          visual: include non-colliding visual geoms (meshes) in the planar model.
          posed: place bodies at their scene poses (so the default configuration shows
            the scene). ``posed=False`` builds the *template* model: every planar body at
            the origin, the pose only in ``qpos`` (keyframe ``init``). Both have the same
            dynamics; the template is what MJX compiles, because a yawed body with world
            slide axes changes the static sparsity of the mass matrix.
        """
        if world not in ("planar", "free"):
            raise ValueError(f"world: unknown {world!r}; known: planar, free")
        return _mjcf(self, world, visual, posed, keyframe=True)

    def compiled_order(self) -> tuple[int, ...]:
        """Scene object indices in compiled order: target first, then the rest by template."""
        others = [i for i in range(len(self.objects)) if i != self.target]
        others.sort(key=lambda i: (_geom_kind(self.objects[i]), i))
        return (self.target, *others)

    def template_key(self) -> tuple:
        """What fixes array shapes and compiled functions: robot kind and geom kinds in order."""
        order = self.compiled_order()
        return (self.robot.kind, tuple(_geom_kind(self.objects[i]) for i in order))


# --------------------------------------------------------------------------- parsing


def _num(raw: dict, key: str, path: str, default: Any = ...) -> float:
    if key not in raw:
        if default is ...:
            raise ValueError(f"{path}.{key}: missing")
        return default
    v = raw[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"{path}.{key}: expected a number, got {v!r}")
    if not math.isfinite(v):
        raise ValueError(f"{path}.{key}: not finite ({v})")
    return float(v)


def _obj(raw: Any, path: str) -> dict:
    if not isinstance(raw, dict):
        raise ValueError(f"{path}: expected an object, got {type(raw).__name__}")
    return raw


def _range(raw: dict, key: str, path: str) -> tuple[float, float]:
    if key not in raw:
        raise ValueError(f"{path}.{key}: missing")
    v = raw[key]
    if not (isinstance(v, list) and len(v) == 2):
        raise ValueError(f"{path}.{key}: expected [lo, hi], got {v!r}")
    lo = _num({"0": v[0]}, "0", f"{path}.{key}")
    hi = _num({"1": v[1]}, "1", f"{path}.{key}")
    if not lo < hi:
        raise ValueError(f"{path}.{key}: lo {lo} must be below hi {hi}")
    return (lo, hi)


def _unknown(raw: dict, allowed: set, path: str) -> None:
    extra = sorted(set(raw) - allowed)
    if extra:
        raise ValueError(f"{path}.{extra[0]}: unknown field; known: {', '.join(sorted(allowed))}")


def _parse(raw: Any) -> Scene:
    raw = _obj(raw, "scene")
    _unknown(raw, _TOP_KEYS, "scene")
    for key in ("version", "workspace", "robot", "objects", "target", "goal"):
        if key not in raw:
            raise ValueError(f"scene.{key}: missing")
    if raw["version"] != SCHEMA_VERSION:
        raise ValueError(f"scene.version: unsupported {raw['version']!r}; expected 1")
    ws_raw = _obj(raw["workspace"], "scene.workspace")
    _unknown(ws_raw, {"x", "y"}, "scene.workspace")
    ws = Workspace(_range(ws_raw, "x", "scene.workspace"), _range(ws_raw, "y", "scene.workspace"))

    r_raw = _obj(raw["robot"], "scene.robot")
    kind = r_raw.get("kind", None)
    if kind is None:
        raise ValueError("scene.robot.kind: missing")
    rk = get_robot(kind)
    pnames = {f.name for f in dataclasses.fields(rk.Params)}
    _unknown(r_raw, {"kind", "x", "y", "yaw"} | pnames, "scene.robot")
    params = []
    for name in sorted(pnames & set(r_raw)):
        v = _num(r_raw, name, "scene.robot")
        if v <= 0:
            raise ValueError(f"scene.robot.{name}: must be positive, got {v}")
        params.append((name, v))
    robot = Robot(
        kind,
        _num(r_raw, "x", "scene.robot"),
        _num(r_raw, "y", "scene.robot"),
        _num(r_raw, "yaw", "scene.robot", 0.0),
        tuple(params),
    )

    objs_raw = raw["objects"]
    if not isinstance(objs_raw, list):
        raise ValueError("scene.objects: expected a list")
    objects = tuple(_parse_object(o, f"scene.objects[{i}]") for i, o in enumerate(objs_raw))

    t = raw["target"]
    if isinstance(t, bool) or not isinstance(t, int):
        raise ValueError(f"scene.target: expected an integer index, got {t!r}")

    g_raw = _obj(raw["goal"], "scene.goal")
    _unknown(g_raw, {"x", "y", "tolerance"}, "scene.goal")
    tol = _num(g_raw, "tolerance", "scene.goal", 0.05)
    if tol <= 0:
        raise ValueError(f"scene.goal.tolerance: must be positive, got {tol}")
    goal = Goal(_num(g_raw, "x", "scene.goal"), _num(g_raw, "y", "scene.goal"), tol)
    return Scene(ws, robot, objects, t, goal)


def _parse_object(raw: Any, path: str) -> Object:
    raw = _obj(raw, path)
    _unknown(raw, _OBJECT_KEYS, path)
    if "category" not in raw:
        raise ValueError(f"{path}.category: missing")
    cat = raw["category"]
    if cat not in library.known_categories():
        raise ValueError(
            f"{path}.category: unknown {cat!r}; known: {', '.join(library.known_categories())}"
        )
    size = None
    if cat in library.GENERIC:
        if "size" not in raw:
            raise ValueError(f"{path}.size: missing (required for generic {cat!r})")
        s = raw["size"]
        want = library.GENERIC_SIZE_LEN[cat]
        if not (isinstance(s, list) and len(s) == want):
            raise ValueError(f"{path}.size: expected {want} numbers for {cat!r}, got {s!r}")
        size = tuple(_num({"v": v}, "v", f"{path}.size") for v in s)
        if min(size) <= 0:
            raise ValueError(f"{path}.size: must be positive, got {list(size)}")
    elif "size" in raw:
        raise ValueError(f"{path}.size: only generic categories take a size, not {cat!r}")
    mass = _num(raw, "mass", path, None)
    if mass is not None and mass <= 0:
        raise ValueError(f"{path}.mass: must be positive, got {mass}")
    friction = _num(raw, "friction", path, None)
    if friction is not None and friction < 0:
        raise ValueError(f"{path}.friction: must be non-negative, got {friction}")
    rest = raw.get("rest", "upright")
    if rest not in library.RESTS:
        raise ValueError(f"{path}.rest: unknown {rest!r}; known: {', '.join(library.RESTS)}")
    collision = raw.get("collision", "footprint")
    if collision not in ("footprint", "primitive"):
        raise ValueError(f"{path}.collision: unknown {collision!r}; known: footprint, primitive")
    return Object(
        cat,
        _num(raw, "x", path),
        _num(raw, "y", path),
        _num(raw, "yaw", path, 0.0),
        size,
        mass,
        friction,
        rest,
        collision,
    )


# --------------------------------------------------------------------------- geometry


def _box_polygon(x, y, yaw, half) -> np.ndarray:
    hx, hy = half
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
    return local @ np.array([[c, s], [-s, c]]) + np.array([x, y])


def _polygon(x, y, yaw, fp: library.Footprint) -> np.ndarray:
    """Footprint as a convex polygon (discs as circumscribed 16-gons), (P, 2)."""
    if fp.kind == "box":
        return _box_polygon(x, y, yaw, fp.half)
    r = fp.half[0] / math.cos(math.pi / 16)
    ang = 2 * np.pi * np.arange(16) / 16
    return np.stack([x + r * np.cos(ang), y + r * np.sin(ang)], axis=1)


def _overlap(a: np.ndarray, b: np.ndarray, margin: float) -> bool:
    """Separating-axis test for convex polygons, shrunk by a small tolerance to allow touching."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        pa, pb = a @ normals.T, b @ normals.T
        gap = np.maximum(pb.min(0) - pa.max(0), pa.min(0) - pb.max(0))
        if np.any(gap > margin - 1e-6):
            return False
    return True


def _inside(poly: np.ndarray, ws: Workspace) -> bool:
    return bool(
        np.all(poly[:, 0] >= ws.x[0])
        and np.all(poly[:, 0] <= ws.x[1])
        and np.all(poly[:, 1] >= ws.y[0])
        and np.all(poly[:, 1] <= ws.y[1])
    )


# --------------------------------------------------------------------------- MJCF


def _geom_kind(o: Object) -> str:
    """The MuJoCo geom type used to collide ``o`` in the planar model."""
    if o.collision == "primitive":
        shape, _ = o.shape_dims
        return {"box": "box", "can": "cylinder", "sphere": "sphere", "bottle": "mesh"}[shape]
    return "box" if o.footprint.kind == "box" else "capsule"


def _check_mjx_pairs(scene: Scene) -> None:
    """Raise ``ValueError`` for any planar contact pair that MJX has no collision function for."""
    from mujoco.mjx._src import collision_driver
    from mujoco.mjx._src.types import GeomType

    gt = {
        "box": GeomType.BOX,
        "capsule": GeomType.CAPSULE,
        "cylinder": GeomType.CYLINDER,
        "sphere": GeomType.SPHERE,
        "mesh": GeomType.MESH,
    }
    kinds = [(f"scene.objects[{i}]", _geom_kind(o)) for i, o in enumerate(scene.objects)]
    pairs = [(("scene.robot", "box"), k) for k in kinds]
    pairs += [(kinds[a], kinds[b]) for a in range(len(kinds)) for b in range(a + 1, len(kinds))]
    for (na, ka), (nb, kb) in pairs:
        t1, t2 = sorted((gt[ka], gt[kb]))
        if (t1, t2) not in collision_driver._COLLISION_FUNC:
            raise ValueError(
                f"{nb}.collision: MJX cannot collide {kb} with {ka} ({na}); "
                "use collision='footprint'"
            )


def _fmt(v) -> str:
    return " ".join(f"{float(x):.9g}" for x in np.ravel(v))


def _object_xml(name: str, o: Object, world: str, visual: bool, posed: bool) -> tuple[str, str]:
    """Returns (asset xml, body xml) for one object."""
    shape, dims = o.shape_dims
    fp = o.footprint
    mass = o.resolved_mass
    mu = o.resolved_friction
    inertia = library.inertia_diag(shape, dims, mass)
    # Side rest: the object is turned 90 degrees about its x axis (y and z swap).
    rest_euler = "0 0 0" if o.rest == "upright" else f"{math.pi / 2:.9g} 0 0"
    if o.rest == "side":
        inertia = (inertia[0], inertia[2], inertia[1])
    asset = ""
    if shape in ("can", "bottle"):
        verts = (
            library.mesh_vertices(o.category)
            if o.category in library.LIBRARY
            else np.asarray(library.mesh_for(shape, dims).vertices)
        )
        asset = f'<mesh name="{name}_mesh" vertex="{_fmt(verts)}"/>\n'
    if shape == "box":
        vis = f'type="box" size="{_fmt(np.array(dims) / 2)}"'
    elif shape == "sphere":
        vis = f'type="sphere" size="{dims[0] / 2:.9g}"'
    else:
        vis = f'type="mesh" mesh="{name}_mesh"'
    rgba = "0.9 0.3 0.2 1" if name == "obj0" else "0.7 0.7 0.6 1"
    inert = f'<inertial pos="0 0 0" mass="{mass:.9g}" diaginertia="{_fmt(inertia)}"/>'
    z = fp.height / 2
    c, s = math.cos(o.yaw), math.sin(o.yaw)

    if world == "free":
        body = (
            f'<body name="{name}" pos="{o.x:.9g} {o.y:.9g} {z + 1e-4:.9g}" euler="0 0 {o.yaw:.9g}">\n'
            f'  <freejoint name="{name}_free"/>\n  {inert}\n'
            f'  <geom name="{name}_geom" {vis} euler="{rest_euler}" friction="{mu} 0.005 0.0001" '
            f'condim="4" solref="{CONTACT_SOLREF}" rgba="{rgba}"/>\n</body>\n'
        )
        return asset, body

    # Planar: slide axes are given in the yawed body frame so that they are world x and y.
    g = mass * GRAVITY
    fl_slide = mu * g
    fl_hinge = mu * g * 0.6 * fp.radius
    jc = f'damping="{0.5 * mass:.6g}" solreffriction="{CONTACT_SOLREF}" armature="0"'
    zc = CONTACT_Z - z
    if not posed:
        o = dataclasses.replace(o, x=0.0, y=0.0, yaw=0.0)
        c, s = 1.0, 0.0
    if _geom_kind(o) == "capsule":
        col = f'type="capsule" size="{fp.half[0]:.9g} {CONTACT_HALF_HEIGHT}"'
    elif _geom_kind(o) == "box":
        col = f'type="box" size="{fp.half[0]:.9g} {fp.half[1]:.9g} {CONTACT_HALF_HEIGHT}"'
    elif _geom_kind(o) == "cylinder":
        col = f'type="cylinder" size="{fp.half[0]:.9g} {CONTACT_HALF_HEIGHT}"'
    elif _geom_kind(o) == "sphere":
        col = f'type="sphere" size="{fp.half[0]:.9g}"'
    else:
        col = f'type="mesh" mesh="{name}_mesh" euler="{rest_euler}"'
        zc = 0.0
    body = (
        f'<body name="{name}" pos="{o.x:.9g} {o.y:.9g} {z:.9g}" euler="0 0 {o.yaw:.9g}">\n'
        f'  <joint name="{name}_x" type="slide" axis="{c:.9g} {-s:.9g} 0" ref="{o.x:.9g}" '
        f'frictionloss="{fl_slide:.6g}" {jc}/>\n'
        f'  <joint name="{name}_y" type="slide" axis="{s:.9g} {c:.9g} 0" ref="{o.y:.9g}" '
        f'frictionloss="{fl_slide:.6g}" {jc}/>\n'
        f'  <joint name="{name}_yaw" type="hinge" axis="0 0 1" ref="{o.yaw:.9g}" '
        f'frictionloss="{fl_hinge:.6g}" {jc}/>\n'
        f"  {inert}\n"
        f'  <geom name="{name}_col" {col} pos="0 0 {zc:.9g}" contype="0" conaffinity="0" '
        f'group="3" rgba="{rgba}"/>\n'
    )
    if visual:
        body += (
            f'  <geom name="{name}_vis" {vis} euler="{rest_euler}" contype="0" conaffinity="0" '
            f'group="1" mass="0" rgba="{rgba}"/>\n'
        )
    body += "</body>\n"
    return asset, body


def _mjcf(scene: Scene, world: str, visual: bool, posed: bool, keyframe: bool,
          obstacle_pairs: bool = True) -> str:  # fmt: skip
    rk = scene.robot.kind_cls()
    rp = scene.robot.resolved_params()
    order = scene.compiled_order()
    assets, bodies, pairs = [], [], []
    for k, i in enumerate(order):
        a, b = _object_xml(f"obj{k}", scene.objects[i], world, visual, posed)
        assets.append(a)
        bodies.append(b)
    ws = scene.workspace
    cx, cy = (ws.x[0] + ws.x[1]) / 2, (ws.y[0] + ws.y[1]) / 2
    hx, hy = (ws.x[1] - ws.x[0]) / 2, (ws.y[1] - ws.y[0]) / 2
    if world == "planar":
        n = len(order)
        frics = [scene.objects[i].resolved_friction for i in order]
        for rg in rk.collision_geoms():
            for k in range(n):
                mu = max(rp.friction, frics[k])
                pairs.append(
                    f'<pair geom1="{rg}" geom2="obj{k}_col" condim="3" friction="{mu} {mu}" '
                    f'solref="{CONTACT_SOLREF}"/>'
                )
        for a in range(n if obstacle_pairs else 1):  # slot 0 is the target
            for b in range(a + 1, n):
                mu = max(frics[a], frics[b])
                pairs.append(
                    f'<pair geom1="obj{a}_col" geom2="obj{b}_col" condim="3" friction="{mu} {mu}" '
                    f'solref="{CONTACT_SOLREF}"/>'
                )
        floor = (
            f'<geom name="table" type="plane" pos="{cx:.9g} {cy:.9g} 0" size="{hx:.9g} {hy:.9g} 0.01" '
            'contype="0" conaffinity="0" rgba="0.85 0.8 0.7 1"/>'
        )
        option = (
            f'<option timestep="{TIMESTEP}" integrator="implicitfast" solver="Newton" '
            f'iterations="{SOLVER_ITERATIONS}" ls_iterations="{LS_ITERATIONS}" cone="pyramidal">'
            '<flag gravity="disable"/></option>'
        )
    else:
        # The robot's bumper sits on slide joints above the floor: only contacts with objects.
        floor = (
            f'<geom name="table" type="plane" pos="{cx:.9g} {cy:.9g} 0" size="{hx + 1:.9g} {hy + 1:.9g} 0.01" '
            'friction="1 0.005 0.0001" rgba="0.85 0.8 0.7 1"/>'
        )
        option = (
            f'<option timestep="{TIMESTEP / 4}" integrator="implicitfast" solver="Newton" '
            'iterations="50" cone="elliptic"/>'
        )
    g = scene.goal
    r = scene.robot
    robot_xml = rk.mjcf_body(rp, r.x if posed else 0.0, r.y if posed else 0.0, r.yaw)
    if world == "free":
        # In the free world the bumper collides with every object (it floats 1 cm above the floor).
        robot_xml = robot_xml.replace('contype="0" conaffinity="0"', 'contype="1" conaffinity="1"')
    contact = "<contact>\n" + "\n".join(pairs) + "\n</contact>\n" if pairs else ""
    # MJX keeps key_qpos as static metadata: a keyframe in the compiled model would make
    # every scene of a template recompile, so compile_scene leaves it out.
    key = f'<keyframe><key name="init" qpos="{_fmt(initial_qpos(scene, world))}"/></keyframe>\n'
    key = key if keyframe else ""
    return (
        '<mujoco model="rmpc_scene">\n'
        '<compiler angle="radian" autolimits="true"/>\n'
        f"{option}\n"
        '<visual><global offwidth="640" offheight="480"/></visual>\n'
        "<asset>\n" + "".join(assets) + "</asset>\n"
        "<worldbody>\n"
        f'<light pos="{cx:.9g} {cy:.9g} 2" dir="0 0 -1" directional="true"/>\n'
        f"{floor}\n"
        f'<site name="goal" type="cylinder" pos="{g.x:.9g} {g.y:.9g} 0.001" '
        f'size="{g.tolerance:.9g} 0.001" rgba="0.1 0.8 0.2 0.5"/>\n'
        + robot_xml
        + "".join(bodies)
        + "</worldbody>\n"
        + contact
        + "<actuator>\n"
        + rk.mjcf_actuators(rp)
        + "</actuator>\n"
        + key
        + "</mujoco>\n"
    )


def initial_qpos(scene: Scene, world: str = "planar") -> np.ndarray:
    """The scene's configuration as qpos (nq,), compiled order, for either world."""
    rk = scene.robot.kind_cls()
    r = scene.robot
    q = [[r.x, r.y, r.yaw][: rk.nq]]
    for i in scene.compiled_order():
        o = scene.objects[i]
        if world == "planar":
            q.append([o.x, o.y, o.yaw])
        else:
            z = o.footprint.height / 2 + 1e-4
            q.append([o.x, o.y, z, math.cos(o.yaw / 2), 0.0, 0.0, math.sin(o.yaw / 2)])
    return np.concatenate([np.asarray(v, np.float64) for v in q])


# --------------------------------------------------------------------------- compilation


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SceneArrays:
    """Per-scene arrays the planners need beyond the MJX model (all traced).

    Attributes:
      goal: (2,) goal position of the target centre.
      tolerance: () success radius.
      shapes: (N, 3) footprint ``(hx, hy, r)`` of each object, compiled order (target first).
      radii: (N,) bounding radius of each footprint.
      robot_radius: () bounding radius of the robot footprint.
      robot_half: (2,) half extents of the robot footprint in the robot's frame.
      robot_yaw: () the robot's yaw in the scene (fixed for the pusher).
    """

    goal: jax.Array
    tolerance: jax.Array
    shapes: jax.Array
    radii: jax.Array
    robot_radius: jax.Array
    robot_half: jax.Array
    robot_yaw: jax.Array


@dataclasses.dataclass(frozen=True)
class CompiledScene:
    """A scene compiled for C MuJoCo and MJX. Host-side object (not a pytree).

    Attributes:
      scene: the source scene.
      mj_model: C MuJoCo model of the planar scene.
      mjx_model: the same model on device.
      mjx_data: initial MJX data (qpos = the scene's poses).
      plan_model: the look-ahead's MJX model when it differs from ``mjx_model`` (with
        ``compile_scene(prune_obstacle_pairs=True)``: no obstacle-obstacle contact pairs),
        else None.
      plan_data: its initial MJX data, or None.
      arrays: per-scene arrays (:class:`SceneArrays`).
      order: scene object index of each compiled object slot (slot 0 is the target).
      robot_qpos: (nr,) qpos addresses of the robot's joints.
      object_qpos: (N, 3) qpos addresses ``(x, y, yaw)`` of each object.
      template: :meth:`Scene.template_key`.
    """

    scene: Scene
    mj_model: Any
    mjx_model: Any
    mjx_data: Any
    arrays: SceneArrays
    order: tuple[int, ...]
    robot_qpos: np.ndarray
    object_qpos: np.ndarray
    template: tuple
    plan_model: Any = None
    plan_data: Any = None

    @property
    def num_objects(self) -> int:
        """N, the number of objects."""
        return len(self.order)

    @property
    def robot(self):
        """The robot-kind class."""
        return self.scene.robot.kind_cls()

    @property
    def robot_params(self):
        """The robot's parameter dataclass."""
        return self.scene.robot.resolved_params()

    def qpos0(self) -> np.ndarray:
        """Initial qpos (nq,) of the scene: robot, then objects in compiled order."""
        return initial_qpos(self.scene, "planar")

    def new_data(self):
        """A fresh ``mujoco.MjData`` of ``mj_model`` at the scene's initial state."""
        d = mujoco.MjData(self.mj_model)
        d.qpos[:] = self.qpos0()
        mujoco.mj_forward(self.mj_model, d)
        return d


def scene_arrays(scene: Scene) -> SceneArrays:
    """The traced per-scene arrays of ``scene`` in compiled order."""
    order = scene.compiled_order()
    fps = [scene.objects[i].footprint for i in order]
    rk = scene.robot.kind_cls()
    return SceneArrays(
        goal=jnp.array([scene.goal.x, scene.goal.y], jnp.float32),
        tolerance=jnp.float32(scene.goal.tolerance),
        shapes=jnp.array([fp.rmp_shape for fp in fps], jnp.float32),
        radii=jnp.array([fp.radius for fp in fps], jnp.float32),
        robot_radius=jnp.float32(rk.radius(scene.robot.resolved_params())),
        robot_half=jnp.array(rk.half_extents(scene.robot.resolved_params()), jnp.float32),
        robot_yaw=jnp.float32(scene.robot.yaw),
    )


def _to_mjx(mj_model, qpos_init: np.ndarray):
    """``(mjx.Model, mjx.Data)`` of a planar C MuJoCo model at ``qpos_init``."""
    try:
        mjx_model = mjx.put_model(mj_model)
    except NotImplementedError as e:  # unsupported features fail here, never in a trace
        raise ValueError(f"scene: MJX cannot compile this scene: {e}") from None
    if mj_model.nhfield == 0:
        # MJX keeps geom bounding radii as static metadata for height-field collision
        # grids only. With no height field they are unused, but they differ between object
        # categories and would make every scene of a template recompile: neutralise them.
        impl = dataclasses.replace(
            mjx_model._impl, geom_rbound_hfield=np.zeros_like(mjx_model._impl.geom_rbound_hfield)
        )
        mjx_model = dataclasses.replace(mjx_model, _impl=impl)
    mj_data = mujoco.MjData(mj_model)
    mj_data.qpos[:] = qpos_init
    mujoco.mj_forward(mj_model, mj_data)
    return mjx_model, mjx.put_data(mj_model, mj_data)


def compile_scene(
    scene: Scene, visual: bool = False, prune_obstacle_pairs: bool = False
) -> CompiledScene:
    """Compile a validated scene to C MuJoCo and MJX (host side, done once per scene).

    Args:
      scene: a validated :class:`Scene`.
      visual: keep visual geoms in the model (off for planning: they cost MJX time).
      prune_obstacle_pairs: also build a look-ahead model without the contact pairs between
        obstacles (``plan_model``; robot-object and target-obstacle pairs stay). Obstacles
        then pass through each other in the planners' imagination, which only matters when
        a push shoves one obstacle into another, and with 6 objects the look-ahead runs ~1.5x
        faster on CPU (docs/benchmarks.md). The world (``mjx_model``, ``mj_model``) keeps every pair.
    """
    qpos_init = initial_qpos(scene, "planar")
    mj_model = mujoco.MjModel.from_xml_string(_mjcf(scene, "planar", visual, posed=False, keyframe=False))
    mjx_model, mjx_data = _to_mjx(mj_model, qpos_init)
    plan_model = plan_data = None
    if prune_obstacle_pairs:
        xml = _mjcf(scene, "planar", visual, posed=False, keyframe=False, obstacle_pairs=False)
        plan_model, plan_data = _to_mjx(mujoco.MjModel.from_xml_string(xml), qpos_init)
    order = scene.compiled_order()
    n = len(order)
    nr = scene.robot.kind_cls().nq
    robot_qpos = np.arange(nr)
    object_qpos = nr + 3 * np.arange(n)[:, None] + np.arange(3)[None, :]
    return CompiledScene(
        scene=scene,
        mj_model=mj_model,
        mjx_model=mjx_model,
        mjx_data=mjx_data,
        arrays=scene_arrays(scene),
        order=order,
        robot_qpos=robot_qpos,
        object_qpos=object_qpos,
        template=scene.template_key(),
        plan_model=plan_model,
        plan_data=plan_data,
    )


# --------------------------------------------------------------------------- random scenes


def random_scene(
    seed: int,
    num_objects: int = 5,
    robot: str = "pusher",
    workspace: Workspace = Workspace((-0.6, 0.6), (-0.45, 0.45)),
    clutter_on_path: float = 0.5,
) -> Scene:
    """A random valid scene, deterministic per ``seed``.

    Objects are drawn from the library without overlap. Object 0 is the target; the goal
    lies 0.3-0.55 m from it, inside the workspace, with room around it for the target and
    room behind the target for the robot to push. With probability ``clutter_on_path`` one
    obstacle is placed near the straight target-goal line (the interesting case).

    Args:
      seed: development seeds are below ``HELDOUT_SEED_START``; held-out evaluation uses
        ``HELDOUT_SEEDS``.
      num_objects: N >= 1, including the target.
      robot: robot kind.
      workspace: table area.
      clutter_on_path: probability of an obstacle near the target-goal line.
    """
    if num_objects < 1:
        raise ValueError(f"num_objects: must be >= 1, got {num_objects}")
    rng = np.random.default_rng(seed)
    names = list(library.LIBRARY)
    rk = get_robot(robot)
    rp = rk.Params()
    for _ in range(1000):
        scene = _try_random_scene(rng, names, num_objects, robot, rk, rp, workspace, clutter_on_path)
        if scene is not None:
            return scene
    raise RuntimeError(f"random_scene: no valid scene found for seed {seed}")


def _try_random_scene(rng, names, n, robot, rk, rp, ws, clutter_on_path):
    m = 0.08  # margin to the workspace edge
    objs: list[Object] = []
    polys: list[np.ndarray] = []

    def free(o: Object, gap: float) -> bool:
        poly = _polygon(o.x, o.y, o.yaw, o.footprint)
        return _inside(poly, ws) and not any(_overlap(poly, p, gap) for p in polys)

    # Target and goal.
    cat = names[rng.integers(len(names))]
    tx = rng.uniform(ws.x[0] + 0.3, ws.x[1] - 0.3)
    ty = rng.uniform(ws.y[0] + 0.2, ws.y[1] - 0.2)
    target = Object(cat, float(tx), float(ty), float(rng.uniform(-np.pi, np.pi)))
    if not free(target, 0.0):
        return None
    objs.append(target)
    polys.append(_polygon(target.x, target.y, target.yaw, target.footprint))
    dist = rng.uniform(0.3, 0.55)
    ang = rng.uniform(-np.pi, np.pi)
    gx, gy = tx + dist * np.cos(ang), ty + dist * np.sin(ang)
    r_t = target.footprint.radius
    if not (ws.x[0] + m + r_t <= gx <= ws.x[1] - m - r_t and ws.y[0] + m + r_t <= gy <= ws.y[1] - m - r_t):
        return None
    goal_dir = np.array([np.cos(ang), np.sin(ang)])
    push_pos = np.array([tx, ty]) - goal_dir * (r_t + rk.radius(rp) + 0.02)

    # Obstacles: the first one optionally near the straight path, the rest anywhere.
    on_path = rng.uniform() < clutter_on_path
    tries = 0
    while len(objs) < n and tries < 200:
        tries += 1
        cat = names[rng.integers(len(names))]
        if on_path and len(objs) == 1:
            s = rng.uniform(0.4, 0.8)
            off = rng.normal(0, 0.04)
            p = np.array([tx, ty]) + s * dist * goal_dir + off * np.array([-goal_dir[1], goal_dir[0]])
        else:
            p = np.array([rng.uniform(*ws.x), rng.uniform(*ws.y)])
        o = Object(cat, float(p[0]), float(p[1]), float(rng.uniform(-np.pi, np.pi)))
        fp = o.footprint
        # Keep the goal region and the initial push position clear.
        if np.hypot(p[0] - gx, p[1] - gy) < r_t + fp.radius + 0.03:
            continue
        if np.linalg.norm(p - push_pos) < rk.radius(rp) + fp.radius + 0.02:
            continue
        if not free(o, 0.01):
            continue
        objs.append(o)
        polys.append(_polygon(o.x, o.y, o.yaw, fp))
    if len(objs) < n:
        return None

    # Robot: anywhere free, at least 0.15 m from the target.
    hx, hy = rk.half_extents(rp)
    for _ in range(100):
        rx = rng.uniform(ws.x[0] + m, ws.x[1] - m)
        ry = rng.uniform(ws.y[0] + m, ws.y[1] - m)
        if np.hypot(rx - tx, ry - ty) < 0.15 + r_t:
            continue
        rpoly = _box_polygon(rx, ry, 0.0, (hx, hy))
        if _inside(rpoly, ws) and not any(_overlap(rpoly, p, 0.02) for p in polys):
            break
    else:
        return None
    scene = Scene(
        ws,
        Robot(robot, float(rx), float(ry), 0.0),
        tuple(objs),
        0,
        Goal(float(gx), float(gy), 0.05),
    )
    scene.validate()
    return scene
