"""The benchmark's timers: a tiny smoke run (no timings), batched look-aheads, the planar sketch."""

import jax
import numpy as np
import pytest
from scene_dicts import make_scene

from rmpc_jax import rmp
from rmpc_jax.bench import planar, throughput
from rmpc_jax.scene import compile_scene, random_scene

_KEYS = {
    "device", "platform", "cores", "jax", "mujoco", "template", "impl", "table_friction", "K", "H",
    "substeps", "batch_size",
    "compile_s", "compilations", "xla_compilations", "plan_compile_s", "plan_compilations",
    "plan_xla_compilations", "lookahead_steps_per_s", "plan_hz", "physics_only_steps_per_s",
    "c_rollout_steps_per_s", "reference_steps_per_s", "ratio_vs_c_rollout", "ratio_vs_reference",
    "lookahead_substeps", "lookahead_timestep", "lookahead_replayed_s", "physics_only_backend",
    "physics_constant_steps_per_s", "rmp_and_reward_fraction", "c_replay_steps_per_s",
    "ratio_vs_c_replay",
}  # fmt: skip


@pytest.mark.slow
def test_measure_smoke():
    # The C look-ahead (what `--backend auto` times on a CPU host) and one object keep the
    # compiles short; the MJX look-ahead the bench times is lookahead_fn's, tested with two
    # devices in test_sharding.py.
    c = compile_scene(random_scene(0, num_objects=1))
    # Two world steps a control step, one look-ahead step of twice the timestep.
    r = throughput.measure(c, samples=2, horizon=2, substeps=2, repeats=1, reference_samples=1,
                      backend="c", lookahead_substeps=1)  # fmt: skip
    assert _KEYS <= set(r), sorted(_KEYS - set(r))
    assert (r["substeps"], r["lookahead_substeps"]) == (2, 1)
    assert r["lookahead_timestep"] == pytest.approx(0.04)
    # The look-ahead's own steps, and the ratios over the same simulated time (world steps).
    assert r["lookahead_steps_per_s"] == pytest.approx(2 * 2 * 1 / r["lookahead_s"])
    assert r["ratio_vs_c_rollout"] == pytest.approx(
        2 * 2 * 2 / r["lookahead_s"] / r["c_rollout_steps_per_s"])  # fmt: skip
    assert r["backend"] == "c"
    assert r["compilations"] == 1 and r["plan_compilations"] == 1
    assert r["xla_compilations"] in (1, -1) and r["plan_xla_compilations"] in (1, -1)
    for k in ("lookahead_steps_per_s", "plan_hz", "c_rollout_steps_per_s", "reference_steps_per_s",
              "physics_only_steps_per_s", "physics_constant_steps_per_s", "c_replay_steps_per_s"):
        assert np.isfinite(r[k]) and r[k] > 0, k
    assert r["physics_only_backend"] == "c" and 0.0 <= r["rmp_and_reward_fraction"] < 1.0
    assert r["ratio_vs_c_replay"] == pytest.approx(
        2 * 2 * 1 / r["lookahead_replayed_s"] / r["c_replay_steps_per_s"])  # fmt: skip


def _pushing_scene():
    """The pusher behind a box: the field pushes it from the first step."""
    box = {"category": "cracker_box", "x": 0.0, "y": 0.0, "yaw": 0.0}
    return compile_scene(make_scene("pusher", (-0.12, 0.0, 0.0), [box], goal=(0.5, 0.0)))


def test_physics_only_replays_the_lookaheads_own_pushes():
    """The profile's physics is the look-ahead's: its recorded controls, stepped again.

    ``physics_only_fn`` on the controls a C look-ahead applied ends where ``mj_step`` on the
    planning model ends with them (float64 C MuJoCo, the state rounded to float32 between
    control steps as in the C look-ahead: 1e-6 m), and those controls push the box (the
    K samples of the old profile's constant control all step alike), so contacts and solver
    work are the look-ahead's.
    """
    import mujoco

    c = _pushing_scene()
    K, H, S = 4, 6, 5
    w = rmp.sample_weights(jax.random.PRNGKey(3), K, include_default=True)
    run, _ = throughput.lookahead_fn(c, K, H, S, backend="c")
    ctrl = run.controls(w)
    assert ctrl.shape == (K, H, c.mj_model.nu)
    got = np.asarray(throughput.physics_only_fn(c, K, H, S, backend="c", ctrl=ctrl)())  # (K, nq)
    m, d = c.lookahead_mj_model, mujoco.MjData(c.lookahead_mj_model)
    box = c.object_qpos[0, 0]
    for k in range(K):
        d.qpos[:], d.qvel[:], d.qacc_warmstart[:] = c.qpos0(), 0.0, 0.0
        for t in range(H):
            d.ctrl[:] = ctrl[k, t]
            mujoco.mj_step(m, d, nstep=S)
        np.testing.assert_allclose(got[k], d.qpos, atol=1e-6, rtol=0)
    assert (got[:, box] - c.qpos0()[box]).max() > 0.01  # pushed
    const = np.asarray(throughput.physics_only_fn(c, K, H, S, backend="c")())  # one constant control
    assert np.ptp(const, axis=0).max() == 0 and np.abs(const - got).max() > 0.01
    with pytest.raises(ValueError, match="ctrl"):
        throughput.physics_only_fn(c, K, H, S, backend="c", ctrl=ctrl[:, :2])
    assert throughput.c_replay_steps_per_s(c, ctrl, S, S, 1, 1) > 0


def test_batched_lookahead_matches_one_vmap():
    """Sequential rollout batches (lax.map, remainder included) give the same returns.

    The batching is the look-ahead's, whatever steps the physics: the C look-ahead keeps
    the test free of two MJX compilations (~35 s each on 2 CPU cores). The pusher starts
    behind the box, so that the five weight vectors push it unlike each other.
    """
    c = _pushing_scene()
    w = rmp.sample_weights(jax.random.PRNGKey(3), 5, include_default=True)
    whole, _ = throughput.lookahead_fn(c, 5, 6, 2, backend="c")
    batched, _ = throughput.lookahead_fn(c, 5, 6, 2, batch_size=2, backend="c")
    ret = np.asarray(whole(w))
    assert np.all(np.isfinite(ret)) and len(np.unique(ret)) >= 4  # the samples differ
    np.testing.assert_allclose(np.asarray(batched(w)), ret, rtol=1e-5, atol=1e-6)


def test_cpu_safe_batch_stays_under_jaxlib_inline_limit():
    from rmpc_jax.physics.rollout import cpu_safe_batch

    for nv in (3, 11, 20, 40):
        b, cost = cpu_safe_batch(nv), -(-(nv**3) // 3)
        assert b >= 1 and b * cost < 2e5
        assert (b + 2) * cost >= 2e5  # and not needlessly small
    assert throughput.parse_batch_size("none", 256, None) is None
    assert throughput.parse_batch_size("8", 256, None) == 8
    assert throughput.parse_batch_size("300", 256, None) is None
    for bad in ("0", "eight"):
        with pytest.raises(ValueError, match="--batch-size"):
            throughput.parse_batch_size(bad, 256, None)


# --------------------------------------------------------------------------- planar sketch


def _planar_bodies(pos, vel):
    """Single-disc bodies (radius 5 cm, 0.4 kg) for the planar sketch."""
    n = len(pos)
    geom = planar.disc_geometry([np.zeros(2)] * n, [0.05] * n, [0.4] * n, discs=2)
    state = (jax.numpy.asarray(pos, np.float32), jax.numpy.zeros(n), jax.numpy.asarray(vel, np.float32), jax.numpy.zeros(n))
    return geom, state


def _planar_run(geom, state, steps, dt, table):
    f = jax.jit(lambda s: jax.lax.fori_loop(0, steps, lambda _, s: planar.planar_step(geom, s, jax.numpy.zeros(2), dt, table), s))
    return f(state)


def test_planar_sketch_contact_conserves_momentum_and_separates():
    # The robot (body 0) rests far away; bodies 1 and 2 overlap by 2 cm, no table friction.
    geom, s0 = _planar_bodies([[1.0, 1.0], [0.0, 0.0], [0.08, 0.0]], np.zeros((3, 2)))
    p, _, v, _ = _planar_run(geom, s0, 200, 0.002, table=0.0)
    p, v = np.asarray(p), np.asarray(v)
    np.testing.assert_allclose(0.4 * (v[1] + v[2]), 0.0, atol=1e-5)  # momentum of the pair
    np.testing.assert_allclose(p[1] + p[2], [0.08, 0.0], atol=1e-5)  # centre of mass at rest
    assert p[2, 0] - p[1, 0] >= 0.1 - 1e-4  # pushed apart to (at least) touching
    np.testing.assert_allclose(p[0], [1.0, 1.0])


def test_planar_sketch_table_friction_stops_a_slide_where_coulomb_says():
    # A can sliding at 0.3 m/s stops after v^2 / (2 mu g) = 9.2 mm (regularised Coulomb: ~).
    geom, s0 = _planar_bodies([[1.0, 1.0], [0.0, 0.0], [-1.0, -1.0]], [[0, 0], [0.3, 0], [0, 0]])
    p, _, v, _ = _planar_run(geom, s0, 500, 0.002, table=0.5)
    expect = 0.3**2 / (2 * 0.5 * 9.81)
    assert abs(float(p[1, 0]) - expect) < 0.15 * expect, float(p[1, 0])
    assert abs(float(v[1, 0])) < 0.01
