"""Look-ahead model variants: the objects' table friction and mass scaled per rollout.

Robust RMPC (:func:`rmpc_jax.planners.rmpc.make` with ``variants > 1``) scores each weight
vector in G versions of the planning model whose objects slide with other frictions and
weigh otherwise, as the perturbed world's objects do (:mod:`rmpc_jax.loop.host`: +-30 %
of both). In the planar model (:mod:`rmpc_jax.scene.mjcf`) an object of mass ``m`` and
table friction ``mu`` is, per planar DoF, a ``frictionloss`` of ``mu m g`` (slides; the
hinge ``mu m g 0.6 r``) and a damping of ``0.5 m``; scaling the friction by ``f`` and the
mass by ``s`` is therefore

* ``dof_frictionloss`` times ``f s`` and ``dof_damping`` times ``s`` on its 3 DoFs;
* ``body_mass``, ``body_subtreemass``, ``body_inertia`` and ``dof_M0`` times ``s``,
  ``body_invweight0`` and ``dof_invweight0`` divided by ``s``,

and, with ``table_friction="isotropic"`` (friction tendons over an object's slides),
``tendon_frictionloss`` times ``f s`` and ``tendon_invweight0`` divided by ``s``; which is
what MuJoCo's compiler gives for the scene with that object's ``mass`` and
``friction`` changed (tested). The contact pairs' frictions (robot-object, object-object)
stay nominal.

Shapes: G variants, N objects (target first), nbody/nv the model's sizes.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from rmpc_jax.constants import DEFAULT_VARIATION

# The mjx.Model fields a variant replaces.
FIELDS = ("body_mass", "body_subtreemass", "body_inertia", "body_invweight0", "dof_invweight0",
          "dof_M0", "dof_damping", "dof_frictionloss", "tendon_frictionloss",
          "tendon_invweight0")  # fmt: skip


def variant_scales(key: jax.Array, variants: int, num_objects: int,
                   variation: float = DEFAULT_VARIATION) -> jax.Array:  # fmt: skip
    """Friction and mass factors (G, N, 2), uniform in ``[1 - variation, 1 + variation]``.

    Variant 0 is the nominal model (all factors 1).
    """
    u = jax.random.uniform(key, (variants, num_objects, 2), minval=-1.0, maxval=1.0)
    return (1.0 + variation * u).at[0].set(1.0)


def object_bodies(model, object_dofs: np.ndarray) -> np.ndarray:
    """Body ids (N,) of the objects whose planar DoFs are ``object_dofs`` (N, 3)."""
    return np.asarray(model.dof_bodyid)[np.asarray(object_dofs)[:, 0]]


def vary_objects(model, object_dofs: np.ndarray, scales: jax.Array) -> dict:
    """The :data:`FIELDS` of ``model`` with each object's friction and mass scaled.

    Args:
      model: the planning ``mjx.Model``.
      object_dofs: (N, 3) static DoF addresses of the objects (the planar model's qpos
        addresses; every joint is 1-DoF).
      scales: (G, N, 2) friction and mass factors (:func:`variant_scales`).

    Returns:
      ``{field: (G, *shape)}``, for ``model.replace(**{k: v[g] for k, v in out.items()})``.
    """
    dofs = np.asarray(object_dofs)
    bodies = object_bodies(model, dofs)
    fric, mass = scales[..., 0], scales[..., 1]  # (G, N)
    g = scales.shape[0]
    nbody, nv = model.body_mass.shape[0], model.dof_damping.shape[0]
    body_s = jnp.ones((g, nbody), scales.dtype).at[:, bodies].set(mass)  # (G, nbody)
    dof_s = jnp.ones((g, nv), scales.dtype).at[:, dofs].set(jnp.repeat(mass[..., None], 3, -1))
    dof_f = jnp.ones((g, nv), scales.dtype).at[:, dofs].set(jnp.repeat(fric[..., None], 3, -1))
    # A friction tendon's first wrap is one of its object's slide joints.
    jnt_body = np.asarray(model.jnt_bodyid)
    wrap = np.asarray(model.wrap_objid)[np.asarray(model.tendon_adr)]  # (ntendon,) joint ids
    obj_of = {int(b): k for k, b in enumerate(bodies)}
    ten = np.array([obj_of.get(int(jnt_body[j]), -1) for j in wrap], np.int32)  # (ntendon,)
    ten_s = jnp.ones((g, len(ten)), scales.dtype)
    ten_f = jnp.ones((g, len(ten)), scales.dtype)
    if len(ten):
        on = np.flatnonzero(ten >= 0)
        ten_s = ten_s.at[:, on].set(mass[:, ten[on]])
        ten_f = ten_f.at[:, on].set(fric[:, ten[on]])
    return {
        "tendon_frictionloss": model.tendon_frictionloss[None] * ten_s * ten_f,
        "tendon_invweight0": model.tendon_invweight0[None] / ten_s,
        "body_mass": model.body_mass[None] * body_s,
        "body_subtreemass": model.body_subtreemass[None] * body_s,
        "body_inertia": model.body_inertia[None] * body_s[..., None],
        "body_invweight0": model.body_invweight0[None] / body_s[..., None],
        "dof_invweight0": model.dof_invweight0[None] / dof_s,
        "dof_M0": model.dof_M0[None] * dof_s,
        "dof_damping": model.dof_damping[None] * dof_s,
        "dof_frictionloss": model.dof_frictionloss[None] * dof_s * dof_f,
    }


def robust_score(returns: jax.Array, quantile: float | None = None) -> jax.Array:
    """One score per sample from its returns in G variants.

    Args:
      returns: (G, K) returns (``-inf`` for a rollout that went non-finite).
      quantile: None: the mean over the variants; q in (0, 1): the q-quantile (the lower
        of the two nearest returns, so that a ``-inf`` stays ``-inf`` below it).

    Returns:
      (K,) scores.
    """
    if quantile is None:
        return jnp.mean(returns, axis=0)
    return jnp.quantile(returns, quantile, axis=0, method="lower")
