"""The planners' input: each control step, the joint state of the planning model's layout.

Every world of :mod:`rmpc_jax.loop` returns an :class:`Observation` from ``reset`` and ``step``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Observation:
    """What a planner sees each control step: the full joint state.

    Attributes:
      qpos: (nq,) robot joints, then ``(x, y, yaw)`` of each object, target first.
      qvel: (nv,) the matching velocities.
    """

    qpos: jax.Array
    qvel: jax.Array


def observe(compiled_or_data: Any) -> Observation:
    """Observation of an ``mjx.Data`` (or of a compiled scene's initial state)."""
    d = getattr(compiled_or_data, "mjx_data", compiled_or_data)
    return Observation(jnp.asarray(d.qpos), jnp.asarray(d.qvel))
