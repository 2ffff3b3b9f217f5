"""RMPC's escape from a stall at the hand-over (``escape_after``; the RC car).

The planner's state counts the control steps in which the target has not moved more than
:data:`ESCAPE_MOVED` from where it last did while the robot's control point is within
:data:`ESCAPE_NEAR` of it (:func:`stall_count`). After N such steps come ``escape_steps =
M`` escaping steps (default :data:`ESCAPE_STEPS`), in which every sample has ``line_gate``
0 and ``stage_distance`` ``escape_stage`` (default :data:`ESCAPE_STAGE`, the clear zone the
floor scenes keep behind the target; :func:`escape_weights`): the push is off and the car
drives its Reeds–Shepp path to a pose that far behind the pre-push pose, from which it
comes in again lined up on a straight run. Then the count starts again. It is meant for the
stall at the hand-over (docs/rccar.md, "Stalls at the hand-over"), where a half lined-up
car's approach and push leaves hold each other, every return is 0 and no sample is
preferred. Shapes: K samples, W weights.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from rmpc_jax import rmp
from rmpc_jax.planners.base import Spec, check_positive, is_number

ESCAPE_MOVED = 0.01  # m: the target has moved (escape counter reset)
ESCAPE_NEAR = 0.6  # m: control point to target centre within which a still target counts
ESCAPE_STAGE = 0.2  # m: stage_distance while escaping (the floor scenes' clear zone)
ESCAPE_STEPS = 30  # control steps of one escape (3 s)
_STAGE = rmp.WEIGHT_NAMES.index("stage_distance")
_GATE = rmp.WEIGHT_NAMES.index("line_gate")


def stall_count(spec: Spec, obs, anchor: jax.Array, still: jax.Array, window=(0, 0)):
    """The escape's counter after observing ``obs``: ``(anchor (2,), still ())``.

    The target has moved when it is more than :data:`ESCAPE_MOVED` from ``anchor`` (which
    then becomes its position, and the count 0); otherwise the count goes up by one while
    the robot's control point is within :data:`ESCAPE_NEAR` of the target, and back to 0
    when it is not. With ``window = (N, M)``, ``M > 0``, a count of N or more (escaping)
    goes up wherever the robot is, and one that would reach N + M starts again at 0; the
    step escapes while the returned count is in ``[N, N + M)``.
    """
    n, m = window
    target = obs.qpos[spec.oq()[0, :2]]
    rq = spec.rq()
    pos, _ = spec.robot.control_point(obs.qpos[rq], obs.qvel[rq])
    moved = ~(jnp.linalg.norm(target - anchor) <= ESCAPE_MOVED)  # an inf anchor has moved
    near = jnp.linalg.norm(pos - target) < ESCAPE_NEAR
    count = still + 1
    if m > 0:
        near = near | (still >= n)  # an escape runs its M steps wherever it drives
        count = jnp.where(count >= n + m, 0, count)
    still = jnp.where(moved | ~near, 0, count).astype(jnp.int32)
    return jnp.where(moved, target, anchor).astype(jnp.float32), still


def check_escape(spec: Spec, search: str, escape_after: int, escape_steps: int,
                 escape_stage: float) -> None:  # fmt: skip
    """Check the escape settings of :func:`rmpc_jax.planners.rmpc.make`.

    Raises:
      ValueError: naming the first invalid field.
    """
    if not isinstance(escape_after, (int, np.integer)) or isinstance(escape_after, bool) \
            or escape_after < 0:
        raise ValueError(f"escape_after: must be an integer >= 0 (0: off), got {escape_after!r}")
    check_positive(escape_steps=escape_steps)
    if not (is_number(escape_stage) and escape_stage >= 0.0):
        raise ValueError(f"escape_stage: must be a number >= 0 (m), got {escape_stage!r}")
    if escape_after and not spec.pose_approach:
        raise ValueError("escape_after: only for a robot with the pose approach (the RC car)")
    if escape_after and search != "sample":
        raise ValueError("escape_after: only for search='sample'")


def escape_weights(weights: jax.Array, escaping: jax.Array, stage: float) -> jax.Array:
    """The samples (K, W) of an escaping step: ``line_gate`` 0, ``stage_distance`` ``stage``.

    ``escaping`` () is whether this step escapes; where it does not, the weights are returned
    as they are.
    """
    weights = weights.at[:, _STAGE].set(jnp.where(escaping, jnp.float32(stage), weights[:, _STAGE]))
    return weights.at[:, _GATE].set(jnp.where(escaping, 0.0, weights[:, _GATE]))
