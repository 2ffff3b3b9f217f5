"""The RC car robot kind: schema, bicycle physics, closed loop (its mapping: test_robots).

Compiles few functions: one jitted MJX control step (shared by every scene below), the
point-attractor policy, the direct planner's step, and one batched RMPC episode (MJX world,
C look-ahead) that runs three scenes of the same template at once.
"""

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from scene_dicts import make_scene

from rmpc_jax import rmp
from rmpc_jax.loop import MjxWorld, run_episodes, run_host_episode
from rmpc_jax.physics.mjx import physics_step
from rmpc_jax.physics.rollout import DEFAULT_SUBSTEPS
from rmpc_jax.planners import make_planner, scene_params
from rmpc_jax.robots import ROBOTS, RcCar, RcCarParams
from rmpc_jax.scene import TIMESTEP, Scene, compile_scene, scene_mjcf

DT = DEFAULT_SUBSTEPS * TIMESTEP  # control period, 0.1 s
P = RcCarParams()

# Bicycle check. The velocity actuators lag their targets with a 0.02 s time constant
# (mass / kv), which shifts the car by up to |dv| * 0.02 s = 6 mm behind the ideal bicycle
# over a 0-0.3 m/s ramp; the yaw actuator (I / kv_yaw ~ 0.01 s) lags similarly.
BICYCLE_POS_TOL = 0.015  # m, over a 4 s, ~1 m drive
BICYCLE_YAW_TOL = 0.02  # rad
SLIP_TOL = 0.01  # m/s, lateral velocity of the rear axle (the no-slip constraint)
GOAL_TOL = 0.02  # m, point attractor
# Control steps of the closed-loop episodes (15 s; the car's study gives a scene at least 300).
# At 100, the off-line detour ended mid re-approach on some x86-64 hosts (2026-12-19, AMD EPYC
# with AVX-512: the box pushed to 5.2 cm of the goal by step 85, then the car backed off to
# line up again; success at step 132 with 150), so the budget, not the behaviour, decided it.
T_PUSH = 150


def car_scene(robot=(0.0, 0.0, 0.0), objects=None, goal=(2.0, 2.5), ws=3.0, **params) -> Scene:
    """A car scene; without ``objects`` the (required) target stands far away."""
    objects = objects or [{"category": "box", "size": [0.08, 0.12, 0.08], "x": 2.5, "y": 2.5}]
    ws = (ws["x"], ws["y"]) if isinstance(ws, dict) else ((-ws, ws), (-ws, ws))
    return make_scene("rccar", robot, objects, goal=goal, workspace=ws, **params)


def push_scene(obstacle, goal=(0.5, 0.0)) -> Scene:
    """A box 0.45 m ahead of the car, a goal beyond it (0.5 m), a soup can at ``obstacle``."""
    box = {"category": "box", "size": [0.08, 0.12, 0.08], "x": 0.0, "y": 0.0}
    can = {"category": "tomato_soup_can", "x": obstacle[0], "y": obstacle[1]}
    ws = {"x": [-0.9, 1.2], "y": [-0.7, 0.7]}
    return car_scene((-0.45, 0.0, 0.0), [box, can], goal=goal, ws=ws)


# --------------------------------------------------------------------------- host side


def test_schema_overrides_mjcf_and_errors():
    s = car_scene((0.1, -0.2, 0.7), max_steer=0.4, wheelbase=0.25)
    p = s.robot.resolved_params()
    assert (p.max_steer, p.wheelbase, p.length) == (0.4, 0.25, 0.30)
    assert Scene.from_json(s.to_json()) == s
    c = compile_scene(s)
    assert c.mj_model.nu == RcCar.nu == 3
    np.testing.assert_allclose(c.qpos0()[:3], [0.1, -0.2, 0.7])
    assert c.template[0] == "rccar"
    # The posed model (C MuJoCo, viewer) has the yaw in its init keyframe.
    m = mujoco.MjModel.from_xml_string(scene_mjcf(s))
    np.testing.assert_allclose(m.key("init").qpos[:3], [0.1, -0.2, 0.7])
    with pytest.raises(ValueError, match="scene.robot: rear_overhang"):
        car_scene(wheelbase=0.4)
    with pytest.raises(ValueError, match="scene.robot.max_steer"):
        car_scene(max_steer=1.6)
    with pytest.raises(ValueError, match="scene.robot.wheels: unknown field"):
        car_scene(wheels=4)
    assert set(ROBOTS) >= {"pusher", "rccar"}


# --------------------------------------------------------------------------- physics


@pytest.fixture(scope="module")
def physics():
    """One jitted control step with a trace counter, shared by every scene of the file."""
    traces = []

    def step(model, data, ctrl):
        traces.append(1)
        return physics_step(model, data, ctrl, DEFAULT_SUBSTEPS)

    return jax.jit(step), traces


def _rear_axle(q):
    return q[:2] + P.rear_axle * np.array([math.cos(q[2]), math.sin(q[2])])


def test_forward_motion_matches_the_kinematic_bicycle(physics):
    step, traces = physics
    c = compile_scene(car_scene((0.0, 0.0, 0.3)))
    cmd_fn = jax.jit(lambda q, qd, cmd: RcCar.command_to_action(P, q, qd, cmd, DT))
    T = 40
    cmds = np.stack([np.minimum(0.3, 0.03 * (np.arange(T) + 1)), 0.4 * np.sin(np.arange(T) / 6)], 1)
    d = c.mjx_data
    q_bike = _rear_axle(np.asarray(d.qpos[:3], np.float64))
    yaw_bike = float(d.qpos[2])
    for t in range(T):
        u = cmd_fn(d.qpos[:3], d.qvel[:3], jnp.asarray(cmds[t], jnp.float32))
        d = step(c.mjx_model, d, RcCar.action_to_ctrl(P, u))
        # Exact bicycle arc of the rear axle for the executed (v, delta) over one step.
        v, delta = float(u[0]), float(u[1])
        om = v * math.tan(delta) / P.wheelbase
        if abs(om) < 1e-9:
            q_bike = q_bike + v * DT * np.array([math.cos(yaw_bike), math.sin(yaw_bike)])
        else:
            r = v / om
            q_bike = q_bike + r * np.array(
                [math.sin(yaw_bike + om * DT) - math.sin(yaw_bike),
                 math.cos(yaw_bike) - math.cos(yaw_bike + om * DT)]
            )  # fmt: skip
        yaw_bike += om * DT
        q = np.asarray(d.qpos[:3], np.float64)
        qd = np.asarray(d.qvel[:3], np.float64)
        n = np.array([-math.sin(q[2]), math.cos(q[2])])
        slip = float(qd[:2] @ n + P.rear_axle * qd[2])  # rear-axle lateral velocity
        assert abs(slip) < SLIP_TOL, f"step {t}: rear axle slips at {slip:.4f} m/s"
        np.testing.assert_allclose(_rear_axle(q), q_bike, atol=BICYCLE_POS_TOL, err_msg=f"step {t}")
        assert abs(q[2] - yaw_bike) < BICYCLE_YAW_TOL, f"step {t}"
    assert np.linalg.norm(q_bike) > 0.9  # it did drive ~1 m
    # A scene of the same template with another pose reuses the compiled step.
    other = compile_scene(car_scene((0.5, -0.3, -2.0)))
    step(other.mjx_model, other.mjx_data, jnp.zeros(3))
    assert len(traces) == 1, "a second car scene recompiled the physics"


@pytest.mark.parametrize("goal", [(0.5, 0.5), (-0.5, 0.0)], ids=["ahead_left", "behind"])
def test_point_attractor_reaches_the_goal(physics, goal):
    """RMPflow's point attractor on the footprint centre, through the car's mapping."""
    step, _ = physics
    c = compile_scene(car_scene())
    a = c.arrays
    none = jnp.zeros((0, 3))

    @jax.jit
    def policy(q, qd, g):
        robot = rmp.RobotState(q[:2], qd[:2], a.robot_radius, half=a.robot_half, yaw=q[2])
        acc = rmp.navigation_accel(robot, g, none, none, rmp.default_weights())
        return RcCar.accel_to_action(P, qd[:3], acc, DT, qpos_r=q[:3])

    d = c.mjx_data
    g = jnp.asarray(goal, jnp.float32)
    us = []
    for _ in range(60):
        u = policy(d.qpos, d.qvel, g)
        d = step(c.mjx_model, d, RcCar.action_to_ctrl(P, u))
        us.append(np.asarray(u))
    err = float(np.linalg.norm(np.asarray(d.qpos[:2]) - np.asarray(goal)))
    assert err < GOAL_TOL, f"final distance {err:.3f} m"
    assert float(np.linalg.norm(d.qvel[:2])) < 0.02
    assert np.all(np.abs(np.array(us)[:, 1]) <= P.max_steer * (1 + 1e-6))
    if goal[0] < 0:
        assert min(u[0] for u in us) < -0.1, "the goal behind is reached in reverse"


# --------------------------------------------------------------------------- closed loop


# Soup-can positions (the box is 0.12 m wide, the can 0.066 m across): far off the path,
# in the way but 7 cm off the line (a straight push hits it), exactly on the line. For the
# last the goal is 0.9 m ahead: with the goal 0.5 m ahead and the can half-way, the box would
# have to follow an arc of radius 0.38 m or less, and a box held on the bumper moves on
# circles of at least 0.57 m (docs/rccar.md, "Detours"), so that layout cannot be solved.
FREE, OFF_LINE, ON_LINE = (0.3, 0.55), (0.3, 0.07), (0.45, 0.0)
GOALS = {ON_LINE: (0.9, 0.0)}


@pytest.fixture(scope="module")
def episodes():
    """RMPC episodes of the three layouts: one compiled, batched call (S = 3).

    The MJX world with the C look-ahead (``backend="c"``), as ``sim_eval`` runs the car on
    CPU hosts: the two engines step the car alike (``tests/test_c_backend_car.py``), and the
    C look-ahead spares this file an MJX look-ahead's compile and run (the file took 145 s
    against 249 s with the MJX look-ahead, back to back on the 2-core CPU, 2026-12-22).
    """
    scenes = [compile_scene(push_scene(o, GOALS.get(o, (0.5, 0.0)))) for o in (FREE, OFF_LINE, ON_LINE)]
    planner = make_planner(scenes[0], "rmpc", samples=16, horizon=12, backend="c")
    return scenes, run_episodes(scenes, planner, T=T_PUSH, key=jax.random.PRNGKey(0))


def test_car_pushes_a_box_to_a_goal_half_a_metre_ahead(episodes):
    _, logs = episodes
    assert bool(logs.success[0]), f"final distance {float(logs.final_distance[0]):.3f} m"
    assert int(logs.collision_events[0]) == 0
    assert int(logs.nan_count[0]) == 0


def test_steering_limit_is_never_exceeded(episodes):
    scenes, logs = episodes
    u = np.asarray(logs.actions)  # (S, T, 4)
    assert np.all(np.abs(u[..., 1]) <= P.max_steer * (1 + 1e-6)), np.abs(u[..., 1]).max()
    ok = jax.vmap(jax.vmap(lambda x: RcCar.within_limits(scenes[0].robot_params, x)))(logs.actions)
    assert bool(jnp.all(ok))


def _obstacle_shift(log, scene, s=None) -> float:
    """How far the obstacle (slot 1) ended from where it stood (m), within the trajectory."""
    q = np.asarray(log.qpos if s is None else log.qpos[s])
    steps = int(log.steps if s is None else log.steps[s])
    xy = q[:, scene.object_qpos[1, :2]]
    return float(np.linalg.norm(xy[steps] - xy[0]))


def test_rmpc_gets_the_car_round_an_obstacle_in_the_way(episodes, physics):
    scenes, logs = episodes
    assert bool(logs.success[1]), f"final distance {float(logs.final_distance[1]):.3f} m"
    # RMPC may graze the can (with the MJX look-ahead, this key: ~1 cm), but it goes round it.
    rmpc_shift = _obstacle_shift(logs, scenes[1], 1)
    assert rmpc_shift < 0.02, f"the can moved {rmpc_shift:.3f} m"
    # The obstacle is in the way: the direct push (obstacles ignored) shoves it.
    step, _ = physics
    params = scene_params(scenes[1])
    world = MjxWorld(params, DEFAULT_SUBSTEPS, physics=lambda m, d, c, _n: step(m, d, c))
    key = jax.random.PRNGKey(0)
    direct = run_host_episode(make_planner(scenes[1], "direct"), world, 60, key, params)
    assert int(direct.collision_events) > 0
    assert _obstacle_shift(direct, scenes[1]) > 5 * rmpc_shift


def test_pose_approach_turns_the_car_onto_the_push_line(physics):
    """Side-on to the push line, the car reaches the pre-push pose and pushes with its bumper.

    With ``pose_approach`` the approach drives Reeds–Shepp paths to the pose behind the box
    (heading along the push, docs/rccar.md); the point attractor leaves the car circling
    here (measured: the box never moves in 120 steps). The episode steps the MJX world with
    the file's compiled control step.
    """
    box = {"category": "box", "size": [0.08, 0.12, 0.08], "x": 0.0, "y": 0.0}
    ws = {"x": [-0.9, 1.2], "y": [-0.7, 0.7]}
    c = compile_scene(car_scene((-0.45, 0.0, np.pi / 2), [box], goal=(0.5, 0.0), ws=ws))
    step, _ = physics
    params = scene_params(c)
    world = MjxWorld(params, DEFAULT_SUBSTEPS, physics=lambda m, d, u, _n: step(m, d, u))
    planner = make_planner(c, "rmp", pose_approach=True)
    log = run_host_episode(planner, world, 120, jax.random.PRNGKey(0), params)
    assert bool(log.success), f"final distance {float(log.final_distance):.3f} m"
    q = np.asarray(log.qpos)
    yaw = q[int(log.steps), c.robot_qpos[2]]
    assert abs((yaw + np.pi) % (2 * np.pi) - np.pi) < 0.35  # pushing forward, along +x
    with pytest.raises(ValueError, match="pose_approach"):
        make_planner(compile_scene(Scene.from_dict({**c.scene.to_dict(), "robot": {"kind": "pusher", "x": -0.45, "y": 0.0}})),
                     "rmp", pose_approach=True)


def test_the_mapping_drives_in_the_gear_of_the_approach_plan():
    """The pose approach is the car's default, and its first move is the plan's.

    Beside and behind the box, facing along the push, the plan backs up first: the gear is
    -1, and the policy's first action reverses. Ahead of the box and facing away from it,
    every short word that backs up drives through the box (0.31-0.37 m of it in collision),
    so the plan loops round forward (+1) on the collision-free word; behind the pose and off
    the axis it drives forward (+1); lined up in contact the push takes over (0: the
    mapping's own gear rule).
    """
    from rmpc_jax.planners.base import field_weights, rmp_inputs, rmp_policy
    from rmpc_jax.rmp.car import car_gear

    box = {"category": "box", "size": [0.08, 0.12, 0.08], "x": 0.0, "y": 0.0}
    ws = {"x": [-1.5, 1.5], "y": [-1.0, 1.0]}
    poses = {(-0.5, 0.45, 0.0): -1.0, (1.2, 0.0, 0.0): 1.0, (-0.8, 0.12, 0.0): 1.0, (-0.19, 0.0, 0.0): 0.0}
    scenes = [compile_scene(car_scene(q, [box], goal=(0.5, 0.0), ws=ws)) for q in poses]
    spec = make_planner(scenes[0], "rmp").spec
    assert spec.pose_approach  # the default for a robot that turns
    assert not make_planner(scenes[0], "rmp", pose_approach=False).spec.pose_approach
    pusher = {**scenes[0].scene.to_dict(), "robot": {"kind": "pusher", "x": -0.8, "y": 0.0}}
    assert not make_planner(compile_scene(Scene.from_dict(pusher)), "rmp").spec.pose_approach
    w = rmp.default_weights()

    @jax.jit
    def gear_and_action(arrays, q, qd):
        gear = car_gear(*rmp_inputs(spec, arrays, q, qd), field_weights(spec, w))
        return gear, rmp_policy(spec, arrays)(q, qd, 0, w)

    for c, want in zip(scenes, poses.values()):
        gear, u = gear_and_action(c.arrays, c.mjx_data.qpos, c.mjx_data.qvel)
        assert float(gear) == want, c.scene.robot
        assert bool(RcCar.within_limits(P, u))
        if want:
            assert float(u[0]) * want > 0, f"{c.scene.robot}: v = {float(u[0]):.3f}"


def test_the_policy_plans_the_approach_once_per_call():
    """``rmp_accel_and_gear`` is ``rmp_accel`` and ``car_gear`` exactly, from one plan.

    The look-ahead's policy calls it once: one Reeds–Shepp word choice (``top_k``) per call,
    where ``rmp_accel`` beside ``car_gear`` plans twice, and inside the look-ahead's scan XLA
    does not merge the two (issue #55: 880 against 581 fusions in the scan body at K = 16).
    """
    from rmpc_jax.planners.base import field_weights, rmp_inputs, rmp_policy
    from rmpc_jax.rmp.car import car_gear

    box = {"category": "box", "size": [0.08, 0.12, 0.08], "x": 0.0, "y": 0.0}
    ws = {"x": [-1.5, 1.5], "y": [-1.0, 1.0]}
    scenes = [compile_scene(car_scene(q, [box], goal=(0.5, 0.0), ws=ws))
              for q in ((-0.5, 0.45, 0.0), (1.2, 0.0, 0.0), (-0.19, 0.0, 0.0))]  # fmt: skip
    spec = make_planner(scenes[0], "rmp").spec
    weights = rmp.sample_weights(jax.random.PRNGKey(0), 4, include_default=True)

    @jax.jit
    def both(arrays, q, qd, w):
        robot, scene = rmp_inputs(spec, arrays, q, qd)
        w = field_weights(spec, w)
        return rmp.rmp_accel_and_gear(robot, scene, w), (rmp.rmp_accel(robot, scene, w),
                                                         car_gear(robot, scene, w))  # fmt: skip

    for c in scenes:
        for w in weights:
            (a, g), (a_ref, g_ref) = both(c.arrays, c.mjx_data.qpos, c.mjx_data.qvel, w)
            np.testing.assert_array_equal(a, a_ref)
            assert float(g) == float(g_ref)
    c = scenes[0]
    jaxpr = str(jax.make_jaxpr(rmp_policy(spec, c.arrays))(c.mjx_data.qpos, c.mjx_data.qvel, 0,
                                                            weights[0]))  # fmt: skip
    assert jaxpr.count("top_k") == 1
    robot, scene = rmp_inputs(spec, c.arrays, c.mjx_data.qpos, c.mjx_data.qvel, turning=False)
    assert rmp.rmp_accel_and_gear(robot, scene, weights[0])[1] is None  # no pose approach


def test_stage_distance_moves_the_approach_goal_back_until_lined_up():
    """Until the car is lined up its Reeds–Shepp goal lies ``stage_distance`` behind the pose.

    A car turned 34 deg off the push direction (``g_line`` = 0) plans exactly as with no
    staging toward a pre-push point moved back by that distance, and differently from no
    staging at the pose itself; lined up behind the box (``g_line`` = 1) it is ignored.
    """
    from rmpc_jax.planners.base import field_weights, rmp_inputs
    from rmpc_jax.rmp.car import car_plan, pose_point
    from rmpc_jax.rmp.geometry import robot_footprint
    from rmpc_jax.rmp.push import push_geometry

    box = {"category": "box", "size": [0.08, 0.12, 0.08], "x": 0.0, "y": 0.0}
    ws = {"x": [-1.5, 1.5], "y": [-1.0, 1.0]}
    turned, lined = (compile_scene(car_scene(q, [box], goal=(0.5, 0.0), ws=ws))
                     for q in ((-0.4, 0.05, 0.6), (-0.25, 0.0, 0.0)))  # fmt: skip
    spec = make_planner(turned, "rmp").spec
    i = rmp.WEIGHT_NAMES.index("stage_distance")

    @jax.jit
    def plan(arrays, q, qd, stage, shift):
        robot, scene = rmp_inputs(spec, arrays, q, qd)
        w = rmp.unpack(field_weights(spec, rmp.default_weights().at[i].set(stage)))
        geo = push_geometry(robot, scene, *robot_footprint(robot), w)
        f, _, g_line, gear = car_plan(robot, scene, pose_point(robot, geo) - shift * geo.u, geo.u,
                                      geo.slack, w)  # fmt: skip
        return f, g_line, gear

    def at(c, stage, shift):
        return [np.asarray(x) for x in plan(c.arrays, c.mjx_data.qpos, c.mjx_data.qvel, stage, shift)]

    staged, moved, bare = at(turned, 0.2, 0.0), at(turned, 0.0, 0.2), at(turned, 0.0, 0.0)
    assert float(staged[1]) == 0.0
    np.testing.assert_allclose(staged[0], moved[0], atol=1e-5)
    assert np.linalg.norm(staged[0] - bare[0]) > 1e-2, (staged, bare)
    lined_a, lined_b = at(lined, 0.0, 0.0), at(lined, 0.2, 0.0)
    assert float(lined_a[1]) == pytest.approx(1.0)
    np.testing.assert_array_equal(lined_a[0], lined_b[0])


@pytest.mark.xfail(
    strict=True,
    reason="known limitation (issue 33, item 6): with the can on the line (0.45 m ahead, a "
    "feasible detour) RMPC here pushes the can; at the study's settings and six variants "
    "(K 16-32, H 24-36, disturbance 1-2, a progress round obstacles; seeds 0-3) every run "
    "either grazes it (1.5-14 cm) or stalls with the box in front of it (docs/rccar.md, 'Detours'; "
    "docs/results/rccar_detour_variants/)",
)
def test_rmpc_gets_the_car_round_an_obstacle_on_the_line(episodes):
    _, logs = episodes
    assert bool(logs.success[2]), f"final distance {float(logs.final_distance[2]):.3f} m"
    assert int(logs.collision_events[2]) == 0
