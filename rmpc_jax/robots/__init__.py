"""Robot kinds: their MJCF, their limits, and the map from an RMP acceleration to controls.

A robot kind is one entry in :data:`ROBOTS`, a class of static methods that satisfies
:class:`RobotKind` (:mod:`rmpc_jax.robots.base`). Each kind knows

* its parameters (a frozen, hashable dataclass, so it can be a static jit argument),
* its MJCF body and actuators (host side, used by :mod:`rmpc_jax.scene`),
* how to read its control point ``(pos (2,), vel (2,))`` out of its joint state,
* how to turn a planar acceleration of that point into an action ``u`` (4,) and the action
  into actuator controls (pure JAX), and how to check the action's limits.

Kinds, one module each: ``"pusher"`` (:mod:`~rmpc_jax.robots.pusher`, holonomic;
``u = (vx, vy, ax, ay)``, the paper's action) and ``"rccar"`` (:mod:`~rmpc_jax.robots.rccar`,
the paper's 1/10-scale RC car; ``u = (v, delta, a, omega)``). Adding a kind means adding one
module with its class and one entry in :data:`ROBOTS`. ``accel_to_action``'s ``qpos_r`` is
optional for the pusher (which ignores it) and required for the car.
"""

from __future__ import annotations

from rmpc_jax.robots.base import CONTACT_HALF_HEIGHT, CONTACT_Z, RobotKind
from rmpc_jax.robots.pusher import Pusher, PusherParams
from rmpc_jax.robots.rccar import RcCar, RcCarParams

ROBOTS: dict[str, RobotKind] = {"pusher": Pusher, "rccar": RcCar}

__all__ = [
    "CONTACT_HALF_HEIGHT",
    "CONTACT_Z",
    "ROBOTS",
    "Pusher",
    "PusherParams",
    "RcCar",
    "RcCarParams",
    "RobotKind",
    "get_robot",
]


def get_robot(kind: str) -> RobotKind:
    """The robot class for ``kind``; raises ``ValueError`` naming the known kinds."""
    if kind not in ROBOTS:
        raise ValueError(f"scene.robot.kind: unknown {kind!r}; known: {', '.join(ROBOTS)}")
    return ROBOTS[kind]
