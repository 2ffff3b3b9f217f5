"""The scene schema (JSON version 1): :class:`Scene`, parsing and validation.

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

Every check raises a ``ValueError`` that names the offending field. The scene's parts
(:class:`Workspace`, :class:`Robot`, :class:`Object`, :class:`Goal`) are in
:mod:`rmpc_jax.scene.parts`.
"""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

from rmpc_jax import library
from rmpc_jax.robots import get_robot
from rmpc_jax.scene.geometry import OVERLAP_MARGIN, box_polygon, inside, overlap, polygon
from rmpc_jax.scene.parts import Goal, Object, Robot, Workspace, geom_kind

SCHEMA_VERSION = 1
MAX_NESTING = 32  # lists and objects inside each other; a valid scene nests 4 deep
# The largest |coordinate| of a workspace bound (m). MJX runs in float32, whose spacing at
# 1 km is 6e-5 m, well below a contact's scale; by 10 km it is 1e-3 m, and at 1e308 m the
# table's size overflows.
MAX_COORDINATE = 1000.0

_OBJECT_KEYS = {"category", "x", "y", "yaw", "size", "mass", "friction", "rest", "collision"}
_TOP_KEYS = {"version", "workspace", "robot", "objects", "target", "goal"}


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
        except RecursionError:
            raise ValueError("scene: malformed JSON: nested too deeply to parse") from None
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
        polys = [polygon(o.x, o.y, o.yaw, o.footprint) for o in self.objects]
        for i, (o, poly) in enumerate(zip(self.objects, polys)):
            if not inside(poly, ws):
                raise ValueError(f"scene.objects[{i}]: footprint lies outside the workspace")
        for i in range(n):
            for j in range(i + 1, n):
                if overlap(polys[i], polys[j], OVERLAP_MARGIN):
                    raise ValueError(f"scene.objects[{i}]: overlaps scene.objects[{j}]")
        rk = self.robot.kind_cls()
        rp = self.robot.resolved_params()
        rpoly = box_polygon(self.robot.x, self.robot.y, self.robot.yaw, rk.half_extents(rp))
        if not inside(rpoly, ws):
            raise ValueError("scene.robot: footprint lies outside the workspace")
        for i, poly in enumerate(polys):
            if overlap(rpoly, poly, 0.0):
                raise ValueError(f"scene.robot: overlaps scene.objects[{i}]")
        g = self.goal
        if not (ws.x[0] <= g.x <= ws.x[1] and ws.y[0] <= g.y <= ws.y[1]):
            raise ValueError(f"scene.goal: ({g.x}, {g.y}) lies outside the workspace")
        check_mjx_pairs(self)

    def compiled_order(self) -> tuple[int, ...]:
        """Scene object indices in compiled order: target first, then the rest by template."""
        others = [i for i in range(len(self.objects)) if i != self.target]
        others.sort(key=lambda i: (geom_kind(self.objects[i]), i))
        return (self.target, *others)

    def template_key(self) -> tuple:
        """What fixes array shapes and compiled functions: robot kind and geom kinds in order."""
        order = self.compiled_order()
        return (self.robot.kind, tuple(geom_kind(self.objects[i]) for i in order))


def check_mjx_pairs(scene: Scene) -> None:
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
    kinds = [(f"scene.objects[{i}]", geom_kind(o)) for i, o in enumerate(scene.objects)]
    pairs = [(("scene.robot", "box"), k) for k in kinds]
    pairs += [(kinds[a], kinds[b]) for a in range(len(kinds)) for b in range(a + 1, len(kinds))]
    for (na, ka), (nb, kb) in pairs:
        t1, t2 = sorted((gt[ka], gt[kb]))
        if (t1, t2) not in collision_driver._COLLISION_FUNC:
            raise ValueError(
                f"{nb}.collision: MJX cannot collide {kb} with {ka} ({na}); "
                "use collision='footprint'"
            )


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


def _check_nesting(raw: Any) -> None:
    """Raise ``ValueError`` naming a list or object nested deeper than ``MAX_NESTING``.

    Iterative, so that neither this check nor the messages of the field checks, which
    print values, can hit Python's recursion limit.
    """
    stack = [(raw, "scene", 1)]
    while stack:
        v, path, depth = stack.pop()
        if isinstance(v, dict):
            items = [(x, f"{path}.{k}") for k, x in v.items()]
        elif isinstance(v, (list, tuple)):
            items = [(x, f"{path}[{i}]") for i, x in enumerate(v)]
        else:
            continue
        if depth > MAX_NESTING:
            raise ValueError(f"{path}: nested deeper than {MAX_NESTING} lists or objects")
        # Every field of a valid scene lies within 4 levels: below that, keep the field's path.
        stack.extend((x, p if depth < 4 else path, depth + 1) for x, p in reversed(items))


def _parse(raw: Any) -> Scene:
    _check_nesting(raw)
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
    for axis, (lo, hi) in (("x", ws.x), ("y", ws.y)):
        if max(-lo, hi) > MAX_COORDINATE:
            raise ValueError(f"scene.workspace.{axis}: must lie within +-{MAX_COORDINATE:g} m "
                             f"(MAX_COORDINATE), got [{lo:g}, {hi:g}]")  # fmt: skip

    r_raw = _obj(raw["robot"], "scene.robot")
    kind = r_raw.get("kind", None)
    if kind is None:
        raise ValueError("scene.robot.kind: missing")
    if not isinstance(kind, str):
        raise ValueError(f"scene.robot.kind: expected a robot kind's name, got {kind!r}")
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
