"""The parts of a scene: its workspace, robot, objects and goal (frozen dataclasses).

:class:`rmpc_jax.scene.Scene` holds them and parses and validates them from JSON
(:mod:`rmpc_jax.scene.schema`); an object's shape, mass and friction resolve through the
object library (:mod:`rmpc_jax.library`).
"""

from __future__ import annotations

import dataclasses
import math

from rmpc_jax import library
from rmpc_jax.robots import get_robot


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


def geom_kind(o: Object) -> str:
    """The MuJoCo geom type used to collide ``o`` in the planar model."""
    if o.collision == "primitive":
        shape, _ = o.shape_dims
        return {"box": "box", "can": "cylinder", "sphere": "sphere", "bottle": "mesh"}[shape]
    return "box" if o.footprint.kind == "box" else "capsule"


@dataclasses.dataclass(frozen=True)
class Goal:
    """Goal position of the target's centre and the success tolerance (m)."""

    x: float
    y: float
    tolerance: float = 0.05
