"""The search over RMPflow weight vectors: draws around a mean, CEM's unit space, the choice.

:func:`sample_around` is RMPC's draw of K weight vectors (row 0 the mean); :func:`to_unit`
and :func:`from_unit` map weights to and from the unit box in which ``search="cem"``
(:mod:`rmpc_jax.planners.cem`) fits its Gaussian; :func:`choose` picks the winning sample
with ties broken by a value (``tie_break``). Shapes: K samples, W weights
(:data:`rmpc_jax.rmp.WEIGHT_NAMES`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from rmpc_jax import rmp
from rmpc_jax.planners.base import check_positive, is_number

SEARCHES = ("sample", "cem")
DEFAULT_STD = 0.25  # unit space: a draw's spread is about half of a uniform draw's (0.29)
DEFAULT_STD_MIN = 0.02  # unit space: 2 % of each weight's range
TIE_TOLERANCE = 1e-4  # m of discounted return: samples this near the best return are tied


def sample_around(key, mean, K: int, ranges=None):
    """K weight vectors (K, W): row 0 is ``mean``, rows 1.. random draws re-centred on it.

    A draw ``s`` from :func:`rmp.sample_weights` is moved to ``mean * s / default`` for
    log-uniform entries and ``mean + s - default`` for the others, then clipped to the ranges.
    """
    ranges = jnp.asarray(rmp.DEFAULT_RANGES if ranges is None else ranges, jnp.float32)
    s = rmp.sample_weights(key, K, ranges)  # (K, W)
    d = rmp.default_weights()[None, :]
    m = mean[None, :]
    log = jnp.asarray(rmp.LOG_UNIFORM)[None, :]
    w = jnp.where(log, m * s / d, m + s - d)
    w = jnp.clip(w, ranges[None, :, 0], ranges[None, :, 1])
    return w.at[0].set(mean)


def _unit_bounds(ranges, ndim: int):
    """``(log?, low, width)`` of the unit map, shaped (1, ..., W) for an ``ndim`` input."""
    ranges = jnp.asarray(rmp.DEFAULT_RANGES if ranges is None else ranges, jnp.float32)
    log = jnp.asarray(rmp.LOG_UNIFORM)
    lo, hi = ranges[:, 0], ranges[:, 1]
    lo = jnp.where(log, jnp.log(jnp.where(log, lo, 1.0)), lo)
    hi = jnp.where(log, jnp.log(jnp.where(log, hi, 1.0)), hi)
    width = jnp.maximum(hi - lo, 0.0)  # 0 for a fixed weight (low == high)
    shape = (1,) * (ndim - 1) + log.shape
    return log.reshape(shape), lo.reshape(shape), width.reshape(shape)


def to_unit(weights: jax.Array, ranges=None) -> jax.Array:
    """Weights (..., W) to the unit space of the search: each range onto [0, 1].

    Log-uniform weights (:data:`rmpc_jax.rmp.LOG_UNIFORM`) map by their log, so that a
    uniform draw in unit space is :func:`rmpc_jax.rmp.sample_weights`' draw.
    """
    log, lo, width = _unit_bounds(ranges, weights.ndim)
    x = jnp.where(log, jnp.log(jnp.where(log, weights, 1.0)), weights)
    return (x - lo) / jnp.where(width > 0.0, width, 1.0)  # a fixed weight maps to 0


def from_unit(z: jax.Array, ranges=None) -> jax.Array:
    """The inverse of :func:`to_unit` for ``z`` (..., W), clipped to the unit box first.

    A fixed weight (``low == high``) comes back as its value whatever ``z``.
    """
    log, lo, width = _unit_bounds(ranges, z.ndim)
    x = lo + jnp.clip(z, 0.0, 1.0) * width
    return jnp.where(log, jnp.exp(x), x)


def all_tied(returns: jax.Array) -> jax.Array:
    """Whether every finite return of (K,) lies within :data:`TIE_TOLERANCE` of the best (bool ()).

    A step of such returns ranks nothing: the choice falls to row 0 (or to ``choose``'s
    value). A step whose returns are all non-finite counts as tied too.
    """
    finite = jnp.isfinite(returns)
    best = jnp.max(jnp.where(finite, returns, -jnp.inf))
    worst = jnp.min(jnp.where(finite, returns, jnp.inf))
    return ~jnp.any(finite) | (worst >= best - TIE_TOLERANCE)


def choose(returns: jax.Array, value: jax.Array) -> jax.Array:
    """The winning sample: the best return, ties within :data:`TIE_TOLERANCE` by ``value``.

    Args:
      returns: (K,) scores (``-inf`` for a non-finite rollout).
      value: (K,) the tie-break value of each sample (higher wins; ``-inf`` never wins).

    Returns:
      () index of the sample with the highest ``value`` among those whose return is within
      the tolerance of the best, the first such index on equal values; ``argmax(returns)``
      where no tied sample has a finite value.
    """
    tied = returns >= jnp.max(returns) - TIE_TOLERANCE
    masked = jnp.where(tied & jnp.isfinite(returns), value, -jnp.inf)
    k = jnp.argmax(masked)
    return jnp.where(jnp.isfinite(masked[k]), k, jnp.argmax(returns))


def check_search(samples: int, search: str, iterations: int, elites: int | None,
                 std_init: float, std_min: float, keep_best: bool) -> int:  # fmt: skip
    """Check the search settings of :func:`rmpc_jax.planners.rmpc.make`; returns E, the number of elites.

    Raises:
      ValueError: naming the first invalid field.
    """
    if search not in SEARCHES:
        raise ValueError(f"search: unknown {search!r}; known: {', '.join(SEARCHES)}")
    check_positive(iterations=iterations)
    if search == "sample":
        if iterations != 1:
            raise ValueError(f"iterations: search='sample' draws once per step, got {iterations}; "
                             "use search='cem' for iterative refinement")  # fmt: skip
        if elites is not None:
            raise ValueError("elites: only for search='cem'")
        return 1
    if keep_best:
        raise ValueError("keep_best: only for search='sample' (search='cem' always warm-starts)")
    if samples < 3:
        raise ValueError(f"samples: search='cem' needs >= 3 (2 fixed rows + draws), got {samples}")
    n = max(2, samples // 8) if elites is None else elites
    check_positive(elites=n)
    if n > samples:
        raise ValueError(f"elites: must be <= samples ({samples}), got {n}")
    if not (is_number(std_init) and 0.0 < std_init <= 1.0):
        raise ValueError(f"std_init: must be a number in (0, 1], got {std_init!r}")
    if not (is_number(std_min) and 0.0 <= std_min <= std_init):
        raise ValueError(f"std_min: must be a number in [0, std_init], got {std_min!r}")
    return int(n)
