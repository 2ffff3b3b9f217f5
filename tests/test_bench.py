"""Tests of the benchmark: the NumPy RMPflow port against JAX, and a tiny smoke run (no timings)."""

import jax
import numpy as np
import pytest

from experiments import bench, reference_rmpc
from rmpc_jax import rmp
from rmpc_jax.scene import compile_scene, random_scene

# float32 JAX against the float64 port: accelerations are O(1) m/s^2 (up to ~6) with root
# metrics of condition up to ~1e3 (avoidance metrics reach 48x their scale), so eps32 * 1e3 *
# headroom. Measured: 2.0e-5 max over the 260 states of test_numpy_port_matches_rmp_accel.
_PORT_TOL = 1e-4  # m/s^2

_KEYS = {
    "device", "platform", "cores", "jax", "mujoco", "template", "K", "H", "substeps", "batch_size",
    "compile_s", "compilations", "xla_compilations", "plan_compile_s", "plan_compilations",
    "plan_xla_compilations", "lookahead_steps_per_s", "plan_hz", "physics_only_steps_per_s",
    "c_rollout_steps_per_s", "reference_steps_per_s", "ratio_vs_c_rollout", "ratio_vs_reference",
}  # fmt: skip


def _port_states(rng, compiled, n):
    """``n`` random (robot, scene) float64 inputs on one compiled scene (M = N - 1 obstacles).

    Robots: the flat pusher (its own yaw or a random one) or a disc. Footprints: the scene's
    boxes and discs, some replaced by stadia (capsules, ``(hx, 0, r)``) and rounded boxes.
    Placements cycle through far (anywhere round the target), pushing (behind the target on
    the goal axis, near contact) and near an object (target or obstacle, any side; overlaps
    included).
    """
    objs0 = compiled.qpos0()[np.asarray(compiled.object_qpos)].astype(np.float64)  # (N, 3)
    shapes0 = np.asarray(compiled.arrays.shapes, np.float64)
    goal = np.asarray(compiled.arrays.goal, np.float64)
    a = compiled.arrays
    out = []
    for k in range(n):
        shapes = shapes0.copy()
        for j in range(len(shapes)):
            if rng.uniform() < 0.2:
                shapes[j] = [rng.uniform(0.02, 0.06), 0.0, rng.uniform(0.01, 0.03)]
            elif rng.uniform() < 0.1:
                shapes[j] = [
                    rng.uniform(0.02, 0.05),
                    rng.uniform(0.01, 0.03),
                    rng.uniform(0.005, 0.02),
                ]
        if rng.uniform() < 0.6:
            half, rad = np.asarray(a.robot_half, np.float64), float(a.robot_radius)
            yaw = float(a.robot_yaw) if rng.uniform() < 0.5 else rng.uniform(-np.pi, np.pi)
        else:
            half, rad, yaw = np.zeros(2), rng.uniform(0.03, 0.08), 0.0
        objs = objs0 + rng.normal(0.0, 0.01, objs0.shape)
        tc = objs[0, :2]
        bound = np.hypot(shapes[:, 0], shapes[:, 1]) + shapes[:, 2]
        if k % 4 == 0:
            p = tc + rng.uniform(-0.35, 0.35, 2)
        elif k % 4 == 1:
            ang = np.arctan2(*(goal - tc)[::-1]) + np.pi + rng.normal(0.0, 0.3)
            reach = bound[0] * rng.uniform(0.5, 1.0) + rad * rng.uniform(0.4, 1.0)
            p = tc + (reach + rng.uniform(-0.01, 0.04)) * np.array([np.cos(ang), np.sin(ang)])
        else:
            j, ang = rng.integers(len(objs)), rng.uniform(-np.pi, np.pi)
            reach = bound[j] + rad * rng.uniform(0.3, 1.0) + rng.uniform(-0.01, 0.08)
            p = objs[j, :2] + reach * np.array([np.cos(ang), np.sin(ang)])
        v = rng.uniform(-0.3, 0.3, 2)
        out.append((p, v, np.float64(rad), half, np.float64(yaw), objs, shapes, goal))
    return out


def test_numpy_port_matches_rmp_accel():
    rng = np.random.default_rng(0)
    states = [
        s
        for seed in (3, 0, 2, 5, 7)
        for s in _port_states(rng, compile_scene(random_scene(seed, num_objects=6)), 48)
    ]
    states += _port_states(rng, compile_scene(random_scene(1, num_objects=1)), 20)  # M = 0
    weights = np.asarray(rmp.sample_weights(jax.random.PRNGKey(1), len(states),
                                            include_default=True))  # fmt: skip
    k = {name: i for i, name in enumerate(rmp.WEIGHT_NAMES)}
    accel = jax.jit(jax.vmap(rmp.rmp_accel))
    f64 = lambda x: np.asarray(x, np.float64)  # noqa: E731
    errors, pushing, detour, near_obstacle = [], 0, 0, 0
    # Every state twice: a robot that turns, and one that pushes with fixed faces (the
    # pusher: snapped push directions, side-steps; a disc's "faces" are those of its yaw).
    for M, faces in ((5, False), (0, False), (5, True), (0, True)):
        idx = [i for i, s in enumerate(states) if len(s[5]) == M + 1]
        # Both sides see the same float32-rounded inputs.
        cols = [np.stack([states[i][j] for i in idx]).astype(np.float32) for j in range(8)]
        p, v, rad, half, yaw, objs, shapes, goal = cols
        robots = rmp.RobotState(p, v, rad, half=half, yaw=yaw, faces=faces)
        scenes = rmp.SceneState(objs[:, 0], shapes[:, 0], objs[:, 1:], shapes[:, 1:], goal)
        w32 = weights[idx].astype(np.float32)
        want = np.asarray(accel(robots, scenes, w32), np.float64)
        for n in range(len(idx)):
            robot, scene = jax.tree.map(lambda x: x[n], (robots, scenes))
            got = reference_rmpc.rmp_accel(robot, scene, w32[n])
            errors.append(np.max(np.abs(got - want[n])))
            # Coverage, read off the port's own geometry.
            tp, ts, op, osh = (
                f64(objs[n, 0]),
                f64(shapes[n, 0]),
                f64(objs[n, 1:]),
                f64(shapes[n, 1:]),
            )
            pose_r, shape_r = reference_rmpc.robot_footprint(
                f64(p[n]), float(rad[n]), half[n], yaw[n]
            )

            def clear(pose, shape):
                return reference_rmpc.pair_jet(pose_r, np.zeros(2), shape_r, pose, shape)[0]

            rel, to_goal = pose_r[:2] - tp[:2], f64(goal[n]) - tp[:2]
            behind = -rel @ to_goal / np.linalg.norm(to_goal) > 0.9 * np.linalg.norm(rel)
            pushing += bool(behind and clear(tp, ts) < 0.02)
            near_obstacle += any(clear(op[j], osh[j]) < 0.05 for j in range(M))
            _, psi = reference_rmpc.push_direction(
                tp, ts, op, osh, f64(goal[n]), np.hypot(ts[0], ts[1]) + ts[2],
                *(float(w32[n, k[name]]) for name in ("detour_margin", "detour_gain", "detour_side")),
            )  # fmt: skip
            detour += abs(psi) > 1e-3
    errors = np.asarray(errors)
    assert len(errors) == 2 * len(states) == 520
    assert pushing >= 40 and detour >= 80 and near_obstacle >= 40, (pushing, detour, near_obstacle)
    assert errors.max() < _PORT_TOL, (errors.max(), int(errors.argmax()))


@pytest.mark.slow
def test_measure_smoke():
    # One object keeps the two MJX compiles (look-ahead, planner) short.
    c = compile_scene(random_scene(0, num_objects=1))
    r = bench.measure(c, samples=2, horizon=2, substeps=1, repeats=1, reference_samples=1,
                      profile=False)  # fmt: skip
    assert _KEYS <= set(r), sorted(_KEYS - set(r))
    assert r["compilations"] == 1 and r["plan_compilations"] == 1
    assert r["xla_compilations"] in (1, -1) and r["plan_xla_compilations"] in (1, -1)
    for k in ("lookahead_steps_per_s", "plan_hz", "c_rollout_steps_per_s", "reference_steps_per_s"):
        assert np.isfinite(r[k]) and r[k] > 0, k


def test_batched_lookahead_matches_one_vmap():
    """Sequential rollout batches (lax.map, remainder included) give the same returns."""
    c = compile_scene(random_scene(0, num_objects=1))
    w = rmp.sample_weights(jax.random.PRNGKey(3), 5, include_default=True)
    whole, _ = bench.lookahead_fn(c, 5, 2, 1)
    batched, _ = bench.lookahead_fn(c, 5, 2, 1, batch_size=2)
    np.testing.assert_allclose(np.asarray(batched(w)), np.asarray(whole(w)), rtol=1e-5, atol=1e-6)


def test_cpu_safe_batch_stays_under_jaxlib_inline_limit():
    from rmpc_jax.rollout import cpu_safe_batch

    for nv in (3, 11, 20, 40):
        b, cost = cpu_safe_batch(nv), -(-(nv**3) // 3)
        assert b >= 1 and b * cost < 2e5
        assert (b + 2) * cost >= 2e5  # and not needlessly small
    assert bench._batch_size("none", 256, None) is None
    assert bench._batch_size("8", 256, None) == 8 and bench._batch_size("300", 256, None) is None
    with pytest.raises(SystemExit):
        bench._batch_size("0", 256, None)


# --------------------------------------------------------------------------- planar sketch


def _planar_bodies(pos, vel):
    """Single-disc bodies (radius 5 cm, 0.4 kg) for experiments.planar_estimate."""
    from experiments.planar_estimate import disc_geometry

    n = len(pos)
    geom = disc_geometry([np.zeros(2)] * n, [0.05] * n, [0.4] * n, discs=2)
    state = (jax.numpy.asarray(pos, np.float32), jax.numpy.zeros(n), jax.numpy.asarray(vel, np.float32), jax.numpy.zeros(n))
    return geom, state


def _planar_run(geom, state, steps, dt, table):
    from experiments.planar_estimate import planar_step

    f = jax.jit(lambda s: jax.lax.fori_loop(0, steps, lambda _, s: planar_step(geom, s, jax.numpy.zeros(2), dt, table), s))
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
