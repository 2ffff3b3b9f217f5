"""The flat weight vector of the field: its layout, defaults and sampling ranges.

All scales, gains, margins and field coefficients of :func:`rmpc_jax.rmp.rmp_accel` live in
one ``weights`` array (W,) laid out as :data:`WEIGHT_NAMES`. :func:`default_weights` are the
fixed weights of the "RMP" baseline and :func:`sample_weights` draws RMPC's K candidates.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

# (name, default, low, high, log-uniform?) -- the single source of the weight layout.
WEIGHT_TABLE: tuple[tuple[str, float, float, float, bool], ...] = (
    ("approach_scale", 1.0, 0.2, 5.0, True),  # metric scale of the robot attractor
    ("approach_gain", 1.0, 0.3, 3.0, True),  # far-field acceleration, m/s^2
    ("approach_damping", 4.0, 1.5, 10.0, True),  # 1/s, both attractors; speed = gain / damping
    ("goal_scale", 1.0, 0.2, 5.0, True),  # metric scale of the target attractor (pushing)
    ("goal_gain", 1.0, 0.3, 3.0, True),  # m/s^2
    ("field_scale", 1.0, 0.2, 5.0, True),  # metric scale of the pushing field
    ("field_speed", 0.25, 0.1, 0.3, False),  # desired speed of the pushing field, m/s
    ("field_a1", 1.0, 0.5, 2.0, True),  # pushing-field coefficients (paper: all 1)
    ("field_a2", 1.0, 0.5, 2.0, True),
    ("field_a3", 1.0, 0.5, 2.0, True),
    ("field_a4", 1.0, 0.5, 2.0, True),
    ("orbit_scale", 2.0, 0.4, 10.0, True),  # metric scale of the go-around leaf
    ("orbit_speed", 0.2, 0.05, 0.3, False),  # tangential speed around the target, m/s
    ("track_gain", 4.0, 1.5, 10.0, True),  # 1/s, velocity tracking of field and orbit
    ("target_scale", 1.0, 0.2, 5.0, True),  # metric scale, robot-vs-target avoidance
    ("target_margin", 0.02, 0.0, 0.05, False),  # m
    ("obstacle_scale", 1.0, 0.2, 5.0, True),  # metric scale, robot-vs-obstacle avoidance
    ("obstacle_margin", 0.03, 0.0, 0.08, False),  # m
    ("carried_scale", 1.0, 0.2, 5.0, True),  # metric scale, target-vs-obstacle avoidance
    ("carried_margin", 0.03, 0.0, 0.08, False),  # m
    ("avoid_range", 0.15, 0.06, 0.3, True),  # distance beyond the margin where avoidance ends, m
    ("avoid_gain", 2.0, 0.5, 5.0, True),  # repulsive acceleration at contact, m/s^2
    ("avoid_damping", 10.0, 2.0, 20.0, True),  # 1/s, damping of the approach speed
    ("damping_scale", 0.1, 0.02, 0.5, True),  # metric scale of the damping leaf
    ("damping_gain", 2.0, 0.5, 5.0, True),  # 1/s
    ("detour_gain", 1.0, 0.0, 1.5, False),  # fraction of the tangent detour (0: straight push)
    ("detour_side", 0.0, -1.0, 1.0, False),  # side bias of the detour (+1 left, -1 right)
    ("detour_margin", 0.04, 0.0, 0.12, False),  # clearance of the detour round an obstacle, m
    ("push_max", 0.26, 0.1, 0.45, False),  # rad: largest angle between the push direction and
    # a face normal of a robot that pushes with fixed faces (RobotState.faces)
    ("push_offset", 0.5, 0.0, 0.9, False),  # fraction of the bumper's spare width shifted
    # away from the obstacles during a detour (0: centred behind the target)
    ("stage_distance", 0.05, 0.05, 0.05, False),  # m: until lined up, a car's pose approach
    # aims this far behind the pre-push pose (rmp.car.car_approach); unused by the pusher.
    # Pinned by default: sampling it over STAGE_RANGE did not help on development scenes.
    ("line_gate", 1.0, 1.0, 1.0, False),  # how far a car's "lined up" (g_line) counts, 0-1:
    # 0 keeps the push off and stages the full stage_distance back (RMPC's escape,
    # planners.sample); pinned at 1; unused by the pusher.
)

WEIGHT_NAMES: tuple[str, ...] = tuple(row[0] for row in WEIGHT_TABLE)
"""Name of each entry of the flat ``weights`` array (W,), in order."""

NUM_WEIGHTS = len(WEIGHT_NAMES)

LOG_UNIFORM: tuple[bool, ...] = tuple(row[4] for row in WEIGHT_TABLE)
"""Whether :func:`sample_weights` draws each weight log-uniformly (scales, gains)."""

DEFAULT_RANGES: np.ndarray = np.array([row[2:4] for row in WEIGHT_TABLE], np.float32)
"""(W, 2) ``[low, high]`` sampling range of each weight; it contains the default."""
DEFAULT_RANGES.setflags(write=False)

STAGE_RANGE: tuple[float, float] = (0.0, 0.2)
"""A sampling range of ``stage_distance`` for RMPC's ``ranges`` (m): opt-in (docs/rccar.md)."""

STREAMS: tuple[int, ...] = (30, 1, 1)
"""How many weights, in layout order, each PRNG stream of :func:`weight_noise` draws.

Stream 0 draws from the key itself, stream ``i > 0`` from ``fold_in(key, STREAM_TAG + i)``.
A weight appended to :data:`WEIGHT_TABLE` gets a stream of its own, so that the earlier
weights' draws, and the episodes of robots that do not use the new weight, stay as they
were for the same key (stream 1: ``stage_distance``, stream 2: ``line_gate``, which only the
car uses).
"""

STREAM_TAG = 0x57A6
"""``fold_in`` data offset of the streams ``i > 0`` of :func:`weight_noise`."""

_DEFAULTS = np.array([row[1] for row in WEIGHT_TABLE], np.float32)
_DEFAULTS.setflags(write=False)
_INDEX = {name: i for i, name in enumerate(WEIGHT_NAMES)}


def default_weights() -> jax.Array:
    """The fixed weights of the "RMP" baseline.

    Returns:
      (W,) float32, laid out as :data:`WEIGHT_NAMES`.
    """
    return jnp.asarray(_DEFAULTS)


def weight_noise(key: jax.Array, K: int, normal: bool = False) -> jax.Array:
    """K rows of standard draws over the weight layout, one PRNG stream per :data:`STREAMS` group.

    Args:
      key: PRNG key; the same key gives the same draws.
      K: number of rows (static).
      normal: standard normal draws (the CEM search's noise) instead of uniform on [0, 1).

    Returns:
      (K, W) float32.
    """
    draw = jax.random.normal if normal else jax.random.uniform
    keys = [key] + [jax.random.fold_in(key, STREAM_TAG + i) for i in range(1, len(STREAMS))]
    return jnp.concatenate([draw(k, (K, n), jnp.float32) for k, n in zip(keys, STREAMS)], axis=1)


def sample_weights(
    key: jax.Array, K: int, ranges: jax.Array | np.ndarray | None = None, include_default=False
) -> jax.Array:
    """Draw K weight vectors, log-uniform for scales and gains, uniform for the rest.

    Args:
      key: PRNG key; the same key gives the same draws (:func:`weight_noise`).
      K: number of samples (static).
      ranges: (W, 2) ``[low, high]`` per weight; :data:`DEFAULT_RANGES` if None. Log-uniform
        entries (:data:`LOG_UNIFORM`) need ``low > 0``.
      include_default: if True, row 0 is :func:`default_weights` (so the baseline is always
        among the candidates) and rows 1.. are random.

    Returns:
      (K, W) float32.
    """
    ranges = jnp.asarray(DEFAULT_RANGES if ranges is None else ranges, jnp.float32)
    if ranges.shape != (NUM_WEIGHTS, 2):
        raise ValueError(f"ranges: shape {ranges.shape}; expected ({NUM_WEIGHTS}, 2)")
    lo, hi = ranges[None, :, 0], ranges[None, :, 1]  # (1, W)
    log = jnp.asarray(LOG_UNIFORM)[None, :]
    t = weight_noise(key, K)  # (K, W)
    linear = lo + t * (hi - lo)
    # Non-log entries may have low = 0: keep log() away from them.
    llo = jnp.log(jnp.where(log, lo, 1.0))
    lhi = jnp.log(jnp.where(log, hi, 1.0))
    w = jnp.where(log, jnp.exp(llo + t * (lhi - llo)), linear)
    if include_default:
        w = w.at[0].set(default_weights())
    return w


def unpack(weights: jax.Array) -> dict[str, jax.Array]:
    """Name -> scalar view of ``weights`` (W,); raises on a wrong shape (static check)."""
    if weights.shape != (NUM_WEIGHTS,):
        raise ValueError(
            f"weights: shape {weights.shape}; expected ({NUM_WEIGHTS},), see rmp.WEIGHT_NAMES"
        )
    return {name: weights[i] for name, i in _INDEX.items()}
