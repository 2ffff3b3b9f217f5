"""The NumPy reference RMPflow port against the JAX field, and that it reads only public names."""

import ast
import importlib
import inspect
import pkgutil

import jax
import numpy as np

from rmpc_jax import reference, rmp
from rmpc_jax.scene import compile_scene, random_scene

# float32 JAX against the float64 port: accelerations are O(1) m/s^2 (up to ~6) with root
# metrics of condition up to ~1e3 (avoidance metrics reach 48x their scale), so eps32 * 1e3 *
# headroom. Measured: 2.0e-5 max over the 260 states of test_numpy_port_matches_rmp_accel.
_PORT_TOL = 1e-4  # m/s^2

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
            got = reference.rmp_accel(robot, scene, w32[n])
            errors.append(np.max(np.abs(got - want[n])))
            # Coverage, read off the port's own geometry.
            tp, ts, op, osh = (
                f64(objs[n, 0]),
                f64(shapes[n, 0]),
                f64(objs[n, 1:]),
                f64(shapes[n, 1:]),
            )
            pose_r, shape_r = reference.robot_footprint(
                f64(p[n]), float(rad[n]), half[n], yaw[n]
            )

            def clear(pose, shape):
                return reference.pair_jet(pose_r, np.zeros(2), shape_r, pose, shape)[0]

            rel, to_goal = pose_r[:2] - tp[:2], f64(goal[n]) - tp[:2]
            behind = -rel @ to_goal / np.linalg.norm(to_goal) > 0.9 * np.linalg.norm(rel)
            pushing += bool(behind and clear(tp, ts) < 0.02)
            near_obstacle += any(clear(op[j], osh[j]) < 0.05 for j in range(M))
            _, psi = reference.push_direction(
                tp, ts, op, osh, f64(goal[n]), np.hypot(ts[0], ts[1]) + ts[2],
                *(float(w32[n, k[name]]) for name in ("detour_margin", "detour_gain", "detour_side")),
            )  # fmt: skip
            detour += abs(psi) > 1e-3
    errors = np.asarray(errors)
    assert len(errors) == 2 * len(states) == 520
    assert pushing >= 40 and detour >= 80 and near_obstacle >= 40, (pushing, detour, near_obstacle)
    assert errors.max() < _PORT_TOL, (errors.max(), int(errors.argmax()))


def test_port_reads_only_public_rmp_names():
    """A port that read private names could silently drift from the library's constants."""
    used = set()
    for info in pkgutil.iter_modules(reference.__path__):  # every module of the port
        tree = ast.parse(inspect.getsource(importlib.import_module(f"{reference.__name__}.{info.name}")))
        used |= {n.attr for n in ast.walk(tree)
                 if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name) and n.value.id == "rmp"}  # fmt: skip
    assert used and not [a for a in used if a.startswith("_")], sorted(used)
    assert all(hasattr(rmp, a) for a in used)
