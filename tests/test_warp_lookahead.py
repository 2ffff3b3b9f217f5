"""The Warp look-ahead backend (resident MuJoCo Warp data) against the MJX-JAX look-ahead.

Skipped without ``warp-lang`` or without a GPU that JAX and Warp see. ``RMPC_WARP_ON_CPU=1``
runs them on Warp's CPU back end instead (slow: MuJoCo Warp's kernels compile for minutes).
"""

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from backend_cases import (
    K,
    assert_push_returns_match,
    at,
    behind_target,
    lookahead_of,
    scene_pair,
)
from jit_check import assert_step_compiles_once

from rmpc_jax.physics.backend import fastest_backend, physics_backend
from rmpc_jax.physics.mjx import physics_step
from rmpc_jax.planners import make_planner, observe, scene_params
from rmpc_jax.planners.base import lookahead_model, make_spec

warp_lookahead = pytest.importorskip("rmpc_jax.physics.warp")
if not warp_lookahead.available():
    pytest.skip("the warp extra (pip install 'rmpc_jax[warp]')", allow_module_level=True)
if not (warp_lookahead.gpu_available() or os.environ.get("RMPC_WARP_ON_CPU") == "1"):
    pytest.skip("no GPU for Warp (RMPC_WARP_ON_CPU=1 runs these on Warp's CPU back end)",
                allow_module_level=True)  # fmt: skip

# m, rad: without contact both integrate the same free motion in float32.
_FREE_TOLERANCE = 1e-5


scenes = pytest.fixture(scope="module")(scene_pair)  # two scenes of one template


@pytest.fixture(scope="module")
def lookaheads(scenes):
    """Jitted look-aheads ``(params, obs) -> Trajectory``: MJX-JAX, and Warp built on scene a."""
    spec = make_spec(scenes[0])
    warp = physics_backend("warp", scenes[0].mj_model, scene_params(scenes[0]).lookahead_model()[0])

    def build(physics):
        return jax.jit(lookahead_of(scenes[0], physics, lambda p: lookahead_model(spec, p)))

    return {"mjx": build(physics_step), "warp": build(warp), "physics": warp}


def test_every_traced_field_drives_the_warp_model(lookaheads):
    physics = lookaheads["physics"]
    assert physics.skipped == ()
    names = {".".join(p) for p in physics.fields}
    assert {"body_mass", "geom_size", "geom_friction", "opt.timestep"} <= names


def test_buffers_cover_what_c_mujoco_measured(scenes):
    b = warp_lookahead.scene_buffers(scenes[0].mj_model, scenes[0].qpos0())
    assert b.measured_contacts >= 1  # the aimed pushes reach the objects
    assert b.contacts >= 2 * b.measured_contacts and b.rows >= b.measured_rows


def test_solver_warnings_switch_only_the_iteration_caps(scenes):
    """Off: MuJoCo Warp's prints of solver and line-search caps go, its overflow prints stay."""
    from mujoco.mjx.third_party import mujoco_warp as mjw

    c = scenes[0]
    model = scene_params(c).lookahead_model()[0]
    buffers = warp_lookahead.Buffers(8, 4, 1, 1)
    loud = warp_lookahead.WarpPhysics(c.mj_model, model, buffers, solver_warnings=True)
    quiet = warp_lookahead.WarpPhysics(c.mj_model, model, buffers, solver_warnings=False)
    every = int(mjw.OverflowType.ALL)  # MuJoCo Warp's default (put_model)
    caps = int(mjw.OverflowType.ITERATIONS | mjw.OverflowType.LS_ITERATIONS)
    assert loud.model.opt.warn_overflow == every
    assert quiet.model.opt.warn_overflow == every & ~caps


@pytest.mark.parametrize("scene", [0, 1])
def test_free_motion_matches_mjx(scene, scenes, lookaheads):
    c = scenes[scene]
    obs = observe(c)  # the robot far from every object
    a = lookaheads["mjx"](scene_params(c), obs)
    b = lookaheads["warp"](scene_params(c), obs)
    np.testing.assert_allclose(np.asarray(b.robot), np.asarray(a.robot), atol=_FREE_TOLERANCE, rtol=0)
    np.testing.assert_allclose(np.asarray(b.objects), np.asarray(a.objects), atol=_FREE_TOLERANCE,
                               rtol=0)  # fmt: skip


@pytest.mark.parametrize("scene", [0, 1])
def test_push_returns_match_mjx(scene, scenes, lookaheads):
    """Scene 1 runs on the Warp model put from scene 0: its values come from the traced model."""
    assert_push_returns_match(lookaheads, "warp", scenes[scene])


def test_repeated_calls_are_the_same(scenes, lookaheads):
    """The resident data carries nothing from one look-ahead to the next."""
    c = scenes[0]
    obs = at(c, behind_target(c))
    first = lookaheads["warp"](scene_params(c), obs)
    lookaheads["warp"](scene_params(scenes[1]), at(scenes[1], behind_target(scenes[1])))
    again = lookaheads["warp"](scene_params(c), obs)
    np.testing.assert_array_equal(np.asarray(again.returns), np.asarray(first.returns))


def test_a_vmap_over_one_scene_matches_and_over_two_is_refused(scenes, lookaheads):
    """sim_eval's episodes vmap the planner over a batch of scenes (``--batch``, default 1)."""
    c = scenes[0]
    params, obs = scene_params(c), at(c, behind_target(c))
    plain = lookaheads["warp"](params, obs).returns
    one = jax.vmap(lookaheads["warp"])(*jax.tree.map(lambda x: x[None], (params, obs))).returns
    # The same physics; XLA compiles the vmapped field and reward apart (float32 round-off).
    np.testing.assert_allclose(np.asarray(one[0]), np.asarray(plain), atol=1e-6, rtol=0)
    two = jax.tree.map(lambda x, y: jnp.stack([x, y]), scene_params(c), scene_params(scenes[1]))
    with pytest.raises(Exception, match="one model per call"):
        jax.block_until_ready(jax.vmap(lookaheads["warp"])(two, jax.tree.map(
            lambda x: jnp.stack([x, x]), obs)).returns)  # fmt: skip


def test_per_rollout_model_fields_are_refused(scenes, lookaheads):
    c = scenes[0]
    spec = make_spec(c)
    params = scene_params(c)
    mass = jnp.tile(params.model.body_mass[None], (K, 1))
    f = lookahead_of(c, lookaheads["physics"], lambda p: lookahead_model(spec, p), horizon=2,
                     model_fields={"body_mass": mass})  # fmt: skip
    with pytest.raises(Exception, match="one model per call"):
        jax.block_until_ready(f(params, observe(c)).returns)


def test_planner_step_jits_once(scenes):
    planner = make_planner(scenes[0], "rmpc", samples=K, horizon=3, search="sample", backend="warp")
    assert_step_compiles_once(planner, scenes)


def test_auto_picks_warp_where_a_gpu_runs_it():
    backend, why = fastest_backend()
    assert backend == ("warp" if warp_lookahead.gpu_available() else "c"), why
