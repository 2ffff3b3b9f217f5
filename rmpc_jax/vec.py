"""Small vector helpers on planar (2,) arrays, shared by the field, the robots and the planners.

Each is written for one vector; callers ``vmap`` them.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

TINY = 1e-12  # squared-norm floor below which a direction is undefined (m^2)


def safe_norm(x: jax.Array) -> jax.Array:
    """Euclidean norm of ``x`` (d,) with a finite (zero) gradient at 0."""
    s = jnp.sum(x * x)
    ok = s > TINY
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, s, 1.0)), 0.0)


def clip_norm(v: jax.Array, max_norm) -> jax.Array:
    """Scale ``v`` (d,) down so that its norm is at most ``max_norm``; NaN-safe at zero."""
    n = jnp.sqrt(jnp.sum(v * v) + TINY)
    return v * jnp.minimum(1.0, max_norm / n)


def smoothstep(t: jax.Array) -> jax.Array:
    """C1 ramp: 0 for t <= 0, 1 for t >= 1, ``3t^2 - 2t^3`` between."""
    t = jnp.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def perp(v: jax.Array) -> jax.Array:
    """``v`` (2,) rotated by +90 deg."""
    return jnp.stack([-v[1], v[0]])


def wrap(a: jax.Array) -> jax.Array:
    """Angle ``a`` wrapped to [-pi, pi)."""
    return jnp.mod(a + jnp.pi, 2.0 * jnp.pi) - jnp.pi
