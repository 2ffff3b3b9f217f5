"""The YCB-like object library: real dimensions and masses, procedural meshes.

Every category has two geometric descriptions:

* a **3D shape** for C MuJoCo worlds where objects stand on a floor and can tip
  (``box`` primitives, or small convex meshes generated with trimesh: cans are
  low-vertex convex prisms, bottles convex hulls of simple profiles);
* a **planar footprint** for the MJX planning model, where objects live on planar
  joints and only their horizontal cross-section matters. A footprint is a box
  (``kind="box"``) or a disc (``kind="disc"``, collided as a vertical capsule,
  because MJX cannot collide cylinders with boxes).

Dimensions follow the YCB object set (Calli et al., 2015), in metres and kilograms,
``dims = (sx, sy, sz)`` with ``sz`` the upright height. The generated meshes are
shipped in ``assets/meshes`` and regenerated deterministically by
``python -m rmpc_jax.library``; nothing is downloaded at run time.
"""

from __future__ import annotations

import dataclasses
import functools
import pathlib

import numpy as np

from rmpc_jax.constants import ASSETS_DIR

MESH_DIR = ASSETS_DIR / "meshes"

# Sides of the convex prisms that stand in for cans: 12 sides = 24 vertices, under the
# ~32-vertex budget that keeps MJX mesh-mesh collisions affordable.
CAN_SIDES = 12
# Vertices per ring of hull profiles (bottles): two rings of 10 plus a cap ring of 6.
PROFILE_SIDES = 10

SHAPES = ("box", "can", "bottle")
# The resting orientations of a scene object: standing on its base, or turned 90 degrees
# about its x axis onto its side (:func:`footprint`). The one definition: the scene schema,
# the MJCF and the detector's rest classes (index order) all read it.
RESTS = ("upright", "side")


@dataclasses.dataclass(frozen=True)
class Category:
    """One library entry.

    Attributes:
      name: category name used in scene JSON.
      shape: ``"box"``, ``"can"`` (a cylinder, diameter ``sx``) or ``"bottle"``.
      dims: ``(sx, sy, sz)`` bounding-box size in metres, ``sz`` upright height.
      mass: kilograms.
      friction: sliding friction coefficient against the table and other objects.
      ycb_id: YCB object id (empty for generic entries).
    """

    name: str
    shape: str
    dims: tuple[float, float, float]
    mass: float
    friction: float = 0.5
    ycb_id: str = ""


# Sizes (mm) and masses (g) from the YCB object-set paper, Table 1.
_YCB = (
    Category("master_chef_can", "can", (0.102, 0.102, 0.139), 0.414, 0.5, "002"),
    Category("cracker_box", "box", (0.158, 0.060, 0.210), 0.411, 0.5, "003"),
    Category("sugar_box", "box", (0.089, 0.038, 0.175), 0.514, 0.5, "004"),
    Category("tomato_soup_can", "can", (0.066, 0.066, 0.101), 0.349, 0.5, "005"),
    Category("mustard_bottle", "bottle", (0.095, 0.058, 0.190), 0.603, 0.5, "006"),
    Category("tuna_fish_can", "can", (0.085, 0.085, 0.033), 0.171, 0.5, "007"),
    Category("pudding_box", "box", (0.110, 0.035, 0.089), 0.187, 0.5, "008"),
    Category("gelatin_box", "box", (0.085, 0.028, 0.073), 0.097, 0.5, "009"),
    Category("potted_meat_can", "box", (0.097, 0.050, 0.082), 0.370, 0.5, "010"),
    Category("bleach_cleanser", "bottle", (0.098, 0.065, 0.250), 1.131, 0.5, "021"),
    Category("wood_block", "box", (0.085, 0.085, 0.200), 0.729, 0.6, "036"),
    Category("foam_brick", "box", (0.075, 0.050, 0.050), 0.028, 0.7, "061"),
)

LIBRARY: dict[str, Category] = {c.name: c for c in _YCB}

# Generic primitives need an explicit ``size`` in the scene; their dims here are defaults
# used only for documentation. ``size`` means (sx, sy, sz) for box, (diameter, height)
# for cylinder and (diameter,) for sphere.
GENERIC = {"box": "box", "cylinder": "can", "sphere": "sphere"}
GENERIC_SIZE_LEN = {"box": 3, "cylinder": 2, "sphere": 1}
GENERIC_DENSITY = 500.0  # kg/m^3 when a generic object gives no mass


def known_categories() -> tuple[str, ...]:
    """All category names a scene may use, library entries first."""
    return tuple(LIBRARY) + tuple(GENERIC)


@dataclasses.dataclass(frozen=True)
class Footprint:
    """Planar cross-section of a resting object, in the object's frame.

    Attributes:
      kind: ``"box"`` or ``"disc"``.
      half: ``(hx, hy)`` half extents (discs: ``(r, r)``).
      height: resting height in metres (the body centre sits at ``height / 2``).
    """

    kind: str
    half: tuple[float, float]
    height: float

    @functools.cached_property
    def radius(self) -> float:
        """Bounding radius of the footprint."""
        return float(np.hypot(*self.half)) if self.kind == "box" else float(self.half[0])

    @property
    def rmp_shape(self) -> tuple[float, float, float]:
        """``(hx, hy, r)`` rounded-box parameters used by the RMPflow distance field."""
        if self.kind == "box":
            return (self.half[0], self.half[1], 0.0)
        return (0.0, 0.0, self.half[0])


def resolve_dims(category: str, size: tuple[float, ...] | None) -> tuple[str, tuple]:
    """Return ``(shape, dims)`` for a category and an optional generic size."""
    if category in LIBRARY:
        c = LIBRARY[category]
        return c.shape, c.dims
    if category == "box":
        return "box", tuple(size)
    if category == "cylinder":
        d, h = size
        return "can", (d, d, h)
    if category == "sphere":
        (d,) = size
        return "sphere", (d, d, d)
    raise KeyError(category)


def footprint(shape: str, dims: tuple, rest: str) -> Footprint:
    """Footprint of an object of ``shape``/``dims`` lying in resting orientation ``rest``.

    ``"side"`` lays the object on its side: it is rotated by 90 degrees about its x axis,
    so a can lying down has a rectangular footprint ``(diameter, height)``. Footprints are
    immutable and cached (perception asks for them thousands of times per control step).
    """
    return _footprint(shape, tuple(dims), rest)


@functools.lru_cache(maxsize=1024)
def _footprint(shape: str, dims: tuple, rest: str) -> Footprint:
    sx, sy, sz = dims
    if shape == "sphere":
        return Footprint("disc", (sx / 2, sx / 2), sx)
    if rest == "upright":
        if shape == "can":
            return Footprint("disc", (sx / 2, sx / 2), sz)
        return Footprint("box", (sx / 2, sy / 2), sz)
    return Footprint("box", (sx / 2, sz / 2), sy)


def inertia_diag(shape: str, dims: tuple, mass: float) -> tuple[float, float, float]:
    """Principal moments of inertia of the upright object (solid box, cylinder, sphere)."""
    sx, sy, sz = dims
    if shape == "can":
        r = sx / 2
        ixx = mass * (3 * r * r + sz * sz) / 12
        return (ixx, ixx, mass * r * r / 2)
    if shape == "sphere":
        i = 2 / 5 * mass * (sx / 2) ** 2
        return (i, i, i)
    return (
        mass * (sy * sy + sz * sz) / 12,
        mass * (sx * sx + sz * sz) / 12,
        mass * (sx * sx + sy * sy) / 12,
    )


def can_mesh(diameter: float, height: float, sides: int = CAN_SIDES):
    """A cylinder as a low-vertex convex prism centred at the origin (trimesh.Trimesh)."""
    import trimesh

    # The circumscribed polygon's apothem equals the radius, so flat faces touch like the can.
    r = diameter / 2 / np.cos(np.pi / sides)
    ang = 2 * np.pi * np.arange(sides) / sides
    ring = np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)
    pts = np.concatenate(
        [np.c_[ring, np.full(sides, -height / 2)], np.c_[ring, np.full(sides, height / 2)]]
    )
    return trimesh.convex.convex_hull(pts)


def bottle_mesh(dims: tuple, sides: int = PROFILE_SIDES):
    """A bottle as the convex hull of an elliptic body profile with a smaller shoulder."""
    import trimesh

    sx, sy, sz = dims
    ang = 2 * np.pi * np.arange(sides) / sides
    ring = np.stack([sx / 2 * np.cos(ang), sy / 2 * np.sin(ang)], axis=1)
    cap_ang = 2 * np.pi * np.arange(6) / 6
    cap = np.stack([0.25 * sy * np.cos(cap_ang), 0.25 * sy * np.sin(cap_ang)], axis=1)
    pts = np.concatenate(
        [
            np.c_[ring, np.full(sides, -sz / 2)],
            np.c_[ring, np.full(sides, 0.15 * sz)],
            np.c_[cap, np.full(6, sz / 2)],
        ]
    )
    return trimesh.convex.convex_hull(pts)


def mesh_for(shape: str, dims: tuple):
    """The generated convex mesh of a can or bottle, or ``None`` for boxes and spheres."""
    if shape == "can":
        return can_mesh(dims[0], dims[2])
    if shape == "bottle":
        return bottle_mesh(dims)
    return None


@functools.lru_cache(maxsize=None)
def mesh_vertices(category: str) -> np.ndarray:
    """Vertices ``(V, 3)`` of a library category's shipped mesh (read from ``assets``)."""
    import trimesh

    path = MESH_DIR / f"{category}.obj"
    if not path.exists():
        raise FileNotFoundError(
            f"{path} is missing; regenerate the library with `python -m rmpc_jax.library`"
        )
    return np.asarray(trimesh.load(path, force="mesh").vertices, dtype=np.float64)


def write_meshes(out_dir: pathlib.Path = MESH_DIR) -> list[pathlib.Path]:
    """Generate every library mesh deterministically into ``out_dir``; returns the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for c in LIBRARY.values():
        mesh = mesh_for(c.shape, c.dims)
        if mesh is None:
            continue
        path = out_dir / f"{c.name}.obj"
        mesh.export(path)
        paths.append(path)
    return paths


def library_table() -> str:
    """The library as a Markdown table (used in the README)."""
    rows = ["| category | YCB id | shape | size x×y×z (mm) | mass (g) | footprint |", "|---|---|---|---|---|---|"]
    for c in LIBRARY.values():
        fp = footprint(c.shape, c.dims, "upright")
        nverts = len(mesh_for(c.shape, c.dims).vertices) if c.shape != "box" else 8
        size = "×".join(f"{1000 * d:.0f}" for d in c.dims)
        rows.append(
            f"| `{c.name}` | {c.ycb_id} | {c.shape} ({nverts} verts) | {size} | "
            f"{1000 * c.mass:.0f} | {fp.kind} |"
        )
    return "\n".join(rows)


def main() -> None:
    """Regenerate ``assets/meshes`` and print the library table."""
    for p in write_meshes():
        print("wrote", p)
    print(library_table())


if __name__ == "__main__":
    main()
