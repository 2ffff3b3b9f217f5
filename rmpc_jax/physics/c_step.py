"""The host call that steps C MuJoCo inside jitted code: a JAX primitive of its own.

**Batching.** The host call batches as ``jax.pure_callback(vmap_method="expand_dims")``
does. Under the look-ahead's vmap over K, and any outer vmap (S scenes), it receives packed
states ``(*B, nq + 2 nv + na + nu)`` and model vectors ``(*M, P)`` with ``M``
broadcastable to ``B``, and steps all ``prod(B)`` simulations in one call, each on its
scene's model.

**Host call.** :func:`c_step_primitive` lowers to XLA's Python callback
(``jax.interpreters.mlir.emit_python_callback``), the mechanism of ``jax.pure_callback``,
without ``pure_callback``'s ``jax.device_put`` of every argument before the host function
sees it. Like ``pure_callback`` it has no derivative rule, and it is pure: XLA may drop or
merge calls whose results are unused or equal.

:class:`rmpc_jax.physics.c.CPhysics` binds it with its own host function.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax.extend.core import Primitive
from jax.interpreters import batching, mlir


def _c_step_abstract(flat, state, *, host, width):
    del host
    if flat.ndim != state.ndim:
        raise ValueError(f"c_step: model vectors {flat.shape} and states {state.shape} differ in rank")
    lead = np.broadcast_shapes(flat.shape[:-1], state.shape[:-1])
    return jax.core.ShapedArray((*lead, width), state.dtype)


def _c_step_impl(flat, state, *, host, width):
    del width
    return jnp.asarray(host(np.asarray(flat), np.asarray(state)))


def _c_step_lowering(ctx, flat, state, *, host, width):
    del width
    result, _, _ = mlir.emit_python_callback(
        ctx, lambda f, x: (host(f, x),), None, [flat, state], ctx.avals_in, ctx.avals_out,
        has_side_effect=False, returns_token=False,
    )  # fmt: skip
    return result


def _c_step_batch(args, dims, *, host, width):
    args = [jnp.expand_dims(x, 0) if d is None else jnp.moveaxis(x, d, 0)
            for x, d in zip(args, dims)]  # fmt: skip
    return c_step_primitive().bind(*args, host=host, width=width), 0


@functools.cache
def c_step_primitive() -> Primitive:
    """The host call of a C MuJoCo control step, registered with JAX on first use.

    ``bind(flat (*M, P), state (*B, n), host=f, width=w) -> (*B', w)``: ``host(flat,
    state)`` runs on NumPy arrays and returns ``(*B', w)``, ``B'`` the broadcast of ``M``
    and ``B`` (which have equal rank); under ``vmap`` an unbatched argument gains a leading
    axis of size 1 (module docstring, "Batching" and "Host call").
    """
    p = Primitive("rmpc_c_step")
    p.def_abstract_eval(_c_step_abstract)
    p.def_impl(_c_step_impl)
    mlir.register_lowering(p, _c_step_lowering)
    batching.primitive_batchers[p] = _c_step_batch
    return p
