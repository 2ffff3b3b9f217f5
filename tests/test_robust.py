"""Robust RMPC: model variants against MuJoCo's compiler, their look-ahead, the score."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rmpc_jax import rmp, variants
from rmpc_jax.physics import rollout
from rmpc_jax.physics.c import CPhysics
from rmpc_jax.planners import make_planner, observe, scene_params
from rmpc_jax.planners.base import controller, make_spec, rmp_policy, start_data, task
from rmpc_jax.scene import Scene, compile_scene

K, H, G = 4, 4, 3


def scene(target: dict | None = None, can: dict | None = None) -> Scene:
    """A sugar box at the origin with a can beside it; the robot touching the box's -x face."""
    return Scene.from_dict({
        "version": 1, "workspace": {"x": [-0.6, 0.9], "y": [-0.6, 0.6]},
        "robot": {"kind": "pusher", "x": -0.08, "y": 0.0, "yaw": 0.0},
        "objects": [{"category": "sugar_box", "x": 0.0, "y": 0.0, "yaw": 0.0, **(target or {})},
                    {"category": "tomato_soup_can", "x": 0.25, "y": 0.05, **(can or {})}],
        "target": 0, "goal": {"x": 0.5, "y": 0.0, "tolerance": 0.05},
    })  # fmt: skip


def _float_fields(model) -> dict:
    out = {}
    for f in dataclasses.fields(model):
        v = getattr(model, f.name)
        if isinstance(v, jax.Array) and jnp.issubdtype(v.dtype, jnp.floating):
            out[f.name] = np.asarray(v)
    return out


@pytest.mark.parametrize("table_friction", ["axes", "isotropic"])
def test_variants_are_the_compilers_model_of_the_scaled_objects(table_friction):
    """Scaled variants are the mjx.Model MuJoCo compiles for the scene with scaled objects.

    Every float field that changes with the objects' mass and friction is a variant field.
    """
    nominal = compile_scene(scene(), table_friction=table_friction)
    target, can = nominal.scene.objects
    fric, mass = (0.8, 1.0), (1.2, 0.9)  # the target's friction stays below the bumper's 0.5
    scaled = compile_scene(scene(
        {"mass": target.resolved_mass * mass[0], "friction": target.resolved_friction * fric[0]},
        {"mass": can.resolved_mass * mass[1], "friction": can.resolved_friction * fric[1]},
    ), table_friction=table_friction)  # fmt: skip
    scales = jnp.asarray([[[1.0, 1.0], [1.0, 1.0]],
                          [[fric[0], mass[0]], [fric[1], mass[1]]]], jnp.float32)  # fmt: skip
    dofs = nominal.object_qpos  # every planar joint is 1-DoF: qpos and DoF addresses agree
    fields = variants.vary_objects(nominal.mjx_model, dofs, scales)
    a, b = _float_fields(nominal.mjx_model), _float_fields(scaled.mjx_model)
    changed = {k for k in a if not np.allclose(a[k], b[k], rtol=1e-6, atol=0)}
    tendons = {"tendon_frictionloss", "tendon_invweight0"}
    want = set(variants.FIELDS) - (set() if table_friction == "isotropic" else tendons)
    assert changed - {"light_poscom0"} == want  # lights: rendering only
    world = 0  # the world body's subtree mass is no object's
    for k, v in fields.items():
        np.testing.assert_allclose(v[0], a[k], rtol=1e-6)  # variant 0: nominal
        got, want = np.asarray(v[1]), b[k]
        if k == "body_subtreemass":
            got, want = got[world + 1 :], want[world + 1 :]
        np.testing.assert_allclose(got, want, rtol=2e-5, err_msg=k)


def test_variant_scales():
    s = np.asarray(variants.variant_scales(jax.random.PRNGKey(0), 64, 3, 0.3))
    assert s.shape == (64, 3, 2)
    np.testing.assert_array_equal(s[0], 1.0)
    assert s.min() >= 0.7 - 1e-6 and s.max() <= 1.3 + 1e-6 and s[1:].std() > 0.1


def test_robust_score_matches_numpy():
    r = np.array([[1.0, -np.inf, 0.5, 2.0], [3.0, 1.0, 0.4, -1.0], [2.0, 2.0, 0.6, 0.0]],
                 np.float32)  # fmt: skip
    np.testing.assert_allclose(variants.robust_score(jnp.asarray(r)), r.mean(axis=0))
    for q in (0.1, 0.5):
        np.testing.assert_array_equal(np.asarray(variants.robust_score(jnp.asarray(r), q)),
                                      np.quantile(r, q, axis=0, method="lower"))  # fmt: skip
    assert np.isneginf(np.asarray(variants.robust_score(jnp.asarray(r), 0.1))[1])


@pytest.fixture(scope="module")
def pushing():
    c = compile_scene(scene())
    return c, make_spec(c), scene_params(c), observe(c)


def test_lookahead_in_variants_is_each_variants_lookahead(pushing):
    """K G rollouts with per-rollout model fields (C backend) equal G look-aheads of one model."""
    c, spec, p, obs = pushing
    physics = CPhysics(c.lookahead_mj_model)
    w = rmp.sample_weights(jax.random.PRNGKey(1), K, include_default=True)
    scales = variants.variant_scales(jax.random.PRNGKey(2), G, spec.num_objects, 0.3)
    model = p.lookahead_model()[0]
    fields = variants.vary_objects(model, spec.oq(), scales)

    def run(model, weights, fields=None):
        return rollout.lookahead(rollout.LookaheadConfig(H, spec.substeps, physics=physics), model,
                                 start_data(p, obs), rmp_policy(spec, p.arrays), controller(spec),
                                 weights, task(spec, p.arrays), model_fields=fields)  # fmt: skip

    batched = jax.jit(run)(model, jnp.tile(w, (G, 1)),
                           {k: jnp.repeat(v, K, axis=0) for k, v in fields.items()})
    one = jax.jit(run)
    moved = []
    for g in range(G):
        ref = one(model.replace(**{k: v[g] for k, v in fields.items()}), w)
        np.testing.assert_allclose(batched.returns[g * K : (g + 1) * K], ref.returns, atol=1e-6)
        np.testing.assert_allclose(batched.objects[g * K : (g + 1) * K], ref.objects, atol=1e-6)
        moved.append(np.asarray(ref.objects[:, -1, 0, 0]))
    assert np.ptp(np.asarray(moved), axis=0).max() > 1e-4  # the variants push differently


def test_robust_planner_with_equal_variants_is_plain_rmpc(pushing):
    """With variation 0 every variant is the nominal model, so robust RMPC acts as RMPC."""
    c, _, p, obs = pushing
    acts = []
    for kw in ({}, {"variants": G, "variation": 0.0, "quantile": 0.25}):
        planner = make_planner(c, "rmpc", samples=K, horizon=H, backend="c", search="sample", **kw)
        state = jax.jit(planner.init)(jax.random.PRNGKey(3), p)
        u, state = jax.jit(planner.step)(state, obs)
        acts.append((np.asarray(u), int(state.last_best)))
    for u, best in acts[1:]:
        np.testing.assert_allclose(u, acts[0][0], atol=1e-6)
        assert best == acts[0][1]


@pytest.mark.parametrize(
    "kw, says",
    [
        ({"variants": 0}, "variants"),
        ({"variants": 2, "variation": 1.0}, "variation"),
        ({"variants": 2, "variation": -0.1}, "variation"),
        ({"variants": 2, "quantile": 1.0}, "quantile"),
        ({"quantile": 0.5}, "quantile"),
    ],
)
def test_bad_robust_settings_name_the_field(pushing, kw, says):
    with pytest.raises(ValueError, match=says):
        make_planner(pushing[0], "rmpc", samples=K, horizon=H, **kw)
