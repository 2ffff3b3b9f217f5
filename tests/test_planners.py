"""Planners: the contract (shapes, limits, no recompile), config checks and behaviour."""

import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scene_dicts import make_scene

from rmpc_jax.loop import MjxWorld, run_episode, run_host_episode
from rmpc_jax.physics.mjx import physics_step
from rmpc_jax.planners import (
    METHODS,
    PAPER,
    STUDY,
    Observation,
    config_keys,
    make_planner,
    observe,
    planner_defaults,
    scene_params,
)
from rmpc_jax.planners.base import lookahead_model
from rmpc_jax.planners.rmpc import CemState, RmpcState
from rmpc_jax.scene import Scene, compile_scene

# Small but real settings: the behaviour tests need the look-ahead to see a push through.
CONFIG = {
    "rmpc": dict(samples=16, horizon=12, search="sample"),
    "rmp": {},
    "mpc": dict(samples=16, horizon=12),
    "open_loop": dict(samples=16, steps=20, rounds=1),
    "direct": {},
}
T = 60


def line_scene(goal_y=0.0, robot=(-0.3, 0.25), obstacle=None) -> Scene:
    objects = [{"category": "sugar_box", "x": 0.0, "y": 0.0, "yaw": 0.0}]
    if obstacle is not None:
        objects.append({"category": "tomato_soup_can", "x": obstacle[0], "y": obstacle[1]})
    return make_scene("pusher", (*robot, 0.0), objects, goal=(0.5, goal_y), workspace=((-0.6, 0.9), (-0.6, 0.6)))


@pytest.fixture(scope="module")
def simple():
    return compile_scene(line_scene())


@pytest.fixture(scope="module")
def jitted_steps(simple):
    """One jitted ``step`` per method with a trace counter, shared by the tests."""
    out = {}
    for m in METHODS:
        planner = make_planner(simple, m, **CONFIG[m])
        traces = []

        def step(state, obs, _p=planner, _t=traces):
            _t.append(1)
            return _p.step(state, obs)

        out[m] = (planner, jax.jit(step), traces)
    return out


@pytest.mark.parametrize("method", METHODS)
def test_contract(method, simple, jitted_steps):
    planner, step, traces = jitted_steps[method]
    # Jitted with the scene's params, init places the state as step returns it.
    state = jax.jit(planner.init)(jax.random.PRNGKey(0), scene_params(simple))
    obs = observe(simple)
    p = simple.robot_params
    for _ in range(2):
        u, state = step(state, obs)
        u = np.asarray(u)
        assert u.shape == (4,)
        assert np.all(np.isfinite(u))
        assert np.linalg.norm(u[:2]) <= p.max_speed * (1 + 1e-5)
        assert np.linalg.norm(u[2:]) <= p.max_accel * (1 + 1e-5)
        obs = Observation(obs.qpos + 1e-3, obs.qvel)
    assert len(traces) == 1, "the second step retraced"
    assert step._cache_size() == 1, "the second step compiled a second executable"


def test_unknown_method_and_config(simple):
    with pytest.raises(ValueError, match="method: unknown 'rmpcc'"):
        make_planner(simple, "rmpcc")
    with pytest.raises(ValueError, match="samples: must be a positive integer"):
        make_planner(simple, "rmpc", samples=0)
    with pytest.raises(ValueError, match="config: unknown 'bogus' for 'rmp'; known: weights"):
        make_planner(simple, "rmp", bogus=1)
    # MPC's settings are its config dataclass's fields; open_loop adds its own.
    assert {"samples", "horizon", "noise"} <= set(config_keys("mpc"))
    assert {"steps", "rounds", "samples"} <= set(config_keys("open_loop"))
    with pytest.raises(ValueError, match="config: unknown 'steps' for 'mpc'"):
        make_planner(simple, "mpc", steps=3)
    with pytest.raises(ValueError, match="shaping"):
        make_planner(simple, "rmpc", shaping=-0.5)
    with pytest.raises(ValueError, match="disturbance"):
        make_planner(simple, "rmpc", disturbance=-1.0)
    # A TypeError raised inside a builder is the builder's own, not a config key's.
    with pytest.raises(TypeError):
        make_planner(simple, "rmp", weights="heavy")


@pytest.mark.parametrize("bad", [0, -2, 2.5, True, "3"])
def test_lookahead_substeps_is_checked(simple, bad):
    with pytest.raises(ValueError, match="lookahead_substeps: must be an integer >= 1"):
        make_planner(simple, "rmpc", lookahead_substeps=bad)


def test_lookahead_substeps_sets_the_imagined_timestep(simple):
    """S_L steps of dt / S_L in the look-ahead's model; the world's model and dt stay."""
    params = scene_params(simple)
    default = make_planner(simple, "rmpc", **CONFIG["rmpc"]).spec
    assert default.lookahead_substeps == default.substeps == 5
    assert lookahead_model(default, params) is params.lookahead_model()[0]
    spec = make_planner(simple, "mpc", lookahead_substeps=3, **CONFIG["mpc"]).spec
    assert (spec.substeps, spec.lookahead_substeps) == (5, 3)
    assert spec.dt == pytest.approx(0.1) and spec.lookahead_timestep == pytest.approx(0.1 / 3)
    model = lookahead_model(spec, params)
    assert float(model.opt.timestep) == pytest.approx(0.1 / 3, rel=1e-6)
    assert float(params.model.opt.timestep) == pytest.approx(0.02)  # the scene's is unchanged
    np.testing.assert_array_equal(np.asarray(model.geom_size), np.asarray(params.model.geom_size))


@pytest.fixture(scope="module")
def simple_logs(simple, jitted_steps):
    """Closed-loop episodes in the MJX world, reusing the contract tests' compiled steps."""
    params = scene_params(simple)
    world = MjxWorld(params, jitted_steps["rmp"][0].spec.substeps)
    logs = {}
    for m in METHODS:
        planner, step, _ = jitted_steps[m]
        logs[m] = run_host_episode(planner, world, T, jax.random.PRNGKey(0), params, step_fn=step)
    return logs


@pytest.mark.parametrize("method", [m for m in METHODS if m != "open_loop"])
def test_closed_loop_methods_reach_the_goal(method, simple_logs):
    log = simple_logs[method]
    assert bool(log.success), f"{method}: final distance {float(log.final_distance):.3f} m"
    assert float(log.final_distance) <= 0.05
    assert int(log.nan_count) == 0


def test_open_loop_runs_and_makes_progress(simple_logs, simple):
    log = simple_logs["open_loop"]
    d0 = float(np.linalg.norm(simple.qpos0()[simple.object_qpos[0, :2]] - np.array([0.5, 0.0])))
    assert np.all(np.isfinite(np.asarray(log.qpos)))
    assert float(log.final_distance) < d0 + 0.05  # it may fail, but it must not blow up


@pytest.fixture(scope="module")
def blocked():
    """An obstacle (a soup can) on the straight line from the target to the goal."""
    return compile_scene(line_scene(robot=(-0.3, 0.0), obstacle=(0.25, 0.0)))


def test_direct_pushes_through_an_obstacle_on_the_line(blocked):
    direct = run_episode(blocked, make_planner(blocked, "direct"), T=80)
    assert int(direct.collision_events) > 0


def test_rmpc_goes_round_an_obstacle_on_the_line(blocked):
    """The flat pusher side-steps the target, pushes it past the can and back to the goal.

    The detour (side-step, relocation behind the target, push) takes ~3-4 s before it gains
    anything, while pushing the can along costs only what the progress earns under the
    paper's reward; so the look-ahead has to see that far: H = 40 (4 s), not 15. These are
    ``make_planner``'s defaults for the pusher (the study's: K = 32, H = 40, CEM x 3, the
    obstacles' motion weighed twice), here with the C look-ahead.
    """
    assert planner_defaults("pusher", "rmpc")["horizon"] == 40
    rmpc = run_episode(blocked, make_planner(blocked, "rmpc", backend="c"), T=120)
    q = np.asarray(rmpc.qpos)
    can = blocked.object_qpos[1, :2]
    assert bool(rmpc.success), f"final distance {float(rmpc.final_distance):.3f}"
    assert int(rmpc.collision_events) == 0
    assert np.linalg.norm(q[-1, can] - q[0, can]) < 0.005  # the can stays where it was
    assert np.max(np.abs(q[:, blocked.object_qpos[0, 1]])) > 0.05  # the target went round


def test_defaults_are_the_robots_study_settings(simple):
    """``make_planner`` fills what the caller leaves out from the robot's row of STUDY."""
    assert planner_defaults("pusher", "rmpc") == dict(samples=32, horizon=40, search="cem",
                                                      iterations=3, disturbance=2.0)  # fmt: skip
    assert planner_defaults("rccar", "rmpc") == dict(samples=16, horizon=24, search="sample",
                                                     iterations=1, disturbance=1.0,
                                                     escape_after=50)  # fmt: skip
    # The search decides the iterations (and the car's escape, "sample" only); given keys
    # are not filled.
    assert "escape_after" not in planner_defaults("rccar", "rmpc", {"search": "cem"})
    assert "escape_after" not in planner_defaults("rccar", "rmpc", {"escape_after": 0})
    assert planner_defaults("pusher", "rmpc", {"search": "sample", "samples": 8}) == dict(
        horizon=40, iterations=1, disturbance=2.0)  # fmt: skip
    assert planner_defaults("rccar", "rmpc", {"search": "cem"})["iterations"] == 3
    assert planner_defaults("pusher", "mpc") == dict(samples=32, horizon=40)
    assert planner_defaults("pusher", "open_loop") == dict(samples=32)
    assert planner_defaults("pusher", "rmp") == {} and planner_defaults("ghost", "rmpc") == {}
    key = jax.random.PRNGKey(0)
    assert isinstance(make_planner(simple, "rmpc", backend="c").init(key), CemState)
    assert isinstance(make_planner(simple, "rmpc", backend="c", search="sample").init(key),
                      RmpcState)  # fmt: skip
    paper = make_planner(simple, "rmpc", backend="c", **PAPER)
    assert isinstance(paper.init(key), RmpcState)
    assert PAPER == dict(samples=64, horizon=20, search="sample", iterations=1, disturbance=1.0)


def test_the_documented_defaults_are_the_study_table():
    """docs/architecture.md's table of defaults is :data:`STUDY`, row by row."""
    doc = (pathlib.Path(__file__).parents[1] / "docs" / "architecture.md").read_text()
    for robot, s in STUDY.items():
        rmpc = f'K = {s.samples}, H = {s.horizon}, `search="{s.search}"`'
        if s.search == "cem":
            rmpc += f", {s.iterations} iterations"
        rmpc += f", disturbance {s.disturbance:g}"
        if s.escape_after:
            rmpc += f", escape after {s.escape_after}"
        row = (f"| `{robot}` | {rmpc} | K = {s.samples}, H = {s.horizon} "
               f"| K = {s.samples} |")  # fmt: skip
        assert row in doc.splitlines(), f"docs/architecture.md has no row {row!r}"


def test_rmp_reaches_an_off_axis_goal():
    """The fixed-yaw pusher reaches a goal 22 deg off its face normal (snapped pushes)."""
    scene = compile_scene(line_scene(goal_y=-0.2, robot=(-0.3, 0.0)))
    log = run_episode(scene, make_planner(scene, "rmp"), T=100)
    assert bool(log.success), f"final distance {float(log.final_distance):.3f}"


def test_embedding_in_user_jit_compiles_once(simple):
    """User code jits its own function that scans the planner's step."""
    planner = make_planner(simple, "rmp")
    traces = []

    @jax.jit
    def user_rollout(params, key):
        traces.append(1)
        state = planner.init(key, params)

        def body(carry, _):
            d, state = carry
            u, state = planner.step(state, Observation(d.qpos, d.qvel))
            ctrl = planner.spec.robot.action_to_ctrl(planner.spec.robot_params, u)
            d = physics_step(params.model, d, ctrl, planner.spec.substeps)
            return (d, state), d.qpos[planner.spec.oq()[0, :2]]

        return jax.lax.scan(body, (params.data, state), None, length=10)[1]

    other = compile_scene(line_scene(goal_y=0.2, robot=(-0.3, -0.2)))
    a = user_rollout(scene_params(simple), jax.random.PRNGKey(0))
    b = user_rollout(scene_params(other), jax.random.PRNGKey(1))
    assert a.shape == b.shape == (10, 2)
    assert len(traces) == 1


def test_approach_distance_is_the_distance_to_the_pre_push_pose():
    """Pusher: Euclidean to the pre-push point; car: the Reeds–Shepp length to the pose."""
    from rmpc_jax import reeds_shepp, rmp

    box = rmp.SceneState(
        target_pose=jnp.array([0.0, 0.0, 0.0]), target_shape=jnp.array([0.05, 0.04, 0.0]),
        obstacle_pose=jnp.zeros((0, 3)), obstacle_shape=jnp.zeros((0, 3)), goal=jnp.array([0.5, 0.0]),
    )  # fmt: skip
    disc = rmp.RobotState(jnp.array([-0.4, 0.3]), jnp.zeros(2), jnp.float32(0.05))
    # Pre-push point: 0.05 (box, behind) + 0.05 (disc) behind the centre, along -x.
    assert float(rmp.approach_distance(disc, box)) == pytest.approx(np.hypot(0.3, 0.3), abs=1e-5)
    R, b, half = 0.48, 0.13, jnp.array([0.15, 0.095])

    def car(x, y, yaw):
        return rmp.RobotState(jnp.array([x, y]), jnp.zeros(2), jnp.float32(0.178), half=half,
                              yaw=jnp.float32(yaw), turn_radius=jnp.float32(R), axle=jnp.float32(b))  # fmt: skip

    # Lined up 0.3 m behind the contact pose (control point at -0.05 - 0.15 = -0.2): straight.
    assert float(rmp.approach_distance(car(-0.5, 0.0, 0.0), box)) == pytest.approx(0.3, abs=1e-5)
    # Side-on at the same place: the Reeds–Shepp length of that pose pair, longer.
    side = float(rmp.approach_distance(car(-0.5, 0.0, np.pi / 2), box))
    ref = reeds_shepp.shortest_path(jnp.array([-0.5, -b, np.pi / 2]), jnp.array([-0.2 - b, 0.0, 0.0]), R)
    assert side == pytest.approx(float(ref.length), abs=1e-5) and side > 0.3
