"""Divergence: a world whose state becomes non-finite, in the statistics and in both engines.

The episode ends at the last finite state, is ``diverged`` and no success, and the step
that went non-finite is a collision event (:mod:`rmpc_jax.loop.log`). Compiles little: one
batched MJX episode of a planner without a look-ahead, and that planner's step.
"""

import json
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scene_dicts import make_scene

from rmpc_jax.loop import (
    MjxWorld,
    PerturbedWorld,
    cut_episode,
    jit_episode,
    run_host_episodes,
    stack_params,
    summarize,
)
from rmpc_jax.metrics import recall_at, summarize_method
from rmpc_jax.planners import Planner, make_planner, scene_params
from rmpc_jax.scene import Scene, compile_scene
from rmpc_jax.study.report import summarize as report_summary
from rmpc_jax.study.rows import episode_row

# The scanned and the host-loop episode run the same MJX physics, compiled as one loop or
# as one call per control step; XLA may fuse them differently (float32 rounding).
HOST_VS_SCAN_TOL = 1e-4  # m, rad
T = 8
NAN_STEP = 3  # the control step whose action is NaN
NEVER = 1000  # a NaN step beyond T: a finite episode
OQ = np.array([[2, 3, 4], [5, 6, 7]])  # target, obstacle (qpos of the hand-made logs)
GOAL = jnp.array([0.3, 0.0])


def pusher_scene() -> Scene:
    """The robot 0.3 m behind a sugar box, a soup can off the line, the goal 0.5 m ahead."""
    objects = [{"category": "sugar_box", "x": 0.0, "y": 0.0, "yaw": 0.0},
               {"category": "tomato_soup_can", "x": 0.3, "y": 0.25}]  # fmt: skip
    return make_scene("pusher", (-0.3, 0.0, 0.0), objects, goal=(0.5, 0.0), workspace=((-0.6, 0.9), (-0.6, 0.6)))


def nan_planner(spec) -> Planner:
    """Drives the robot along +x at 0.3 m/s; its action is NaN at the step ``key[1]``.

    The step is read from the key, so that one compiled episode runs both a diverging
    and a finite episode side by side.
    """

    def init(key, params=None):
        return jnp.int32(0), key[1].astype(jnp.int32)

    def step(state, obs):
        t, t_nan = state
        u = jnp.where(t == t_nan, jnp.nan, jnp.array([0.3, 0.0, 0.0, 0.0], jnp.float32))
        return u, (t + 1, t_nan)

    return Planner(init, step, spec)


@pytest.fixture(scope="module")
def compiled():
    return compile_scene(pusher_scene())


@pytest.fixture(scope="module")
def planner(compiled):
    return nan_planner(make_planner(compiled, "direct").spec)


@pytest.fixture(scope="module")
def inputs(compiled):
    """Params of two copies of the scene, and keys: NaN at NAN_STEP, and never."""
    params = stack_params([scene_params(compiled)] * 2)
    keys = jnp.array([[0, NAN_STEP], [0, NEVER]], jnp.uint32)
    return params, keys


@pytest.fixture(scope="module")
def scanned(planner, inputs):
    return jit_episode(planner, T, batched=True)(*inputs)


def trajectory() -> np.ndarray:
    """(T + 1, 8) qpos of a finite episode: the target advances 0.02 m a step, nothing else moves."""
    q = np.zeros((T + 1, 8), np.float32)
    q[:, 2] = 0.02 * np.arange(T + 1)
    q[:, 5] = 1.0
    return q


def log_of(q, goal=GOAL, tolerance=0.01):
    return summarize(jnp.asarray(q), jnp.zeros((len(q) - 1, 4)), goal, tolerance, OQ, 2)


# --------------------------------------------------------------------------- statistics


@pytest.mark.parametrize("column", [0, 5, 7], ids=["robot", "obstacle_x", "obstacle_yaw"])
def test_a_non_finite_state_ends_the_trajectory_as_a_collision(column):
    """NaN from qpos[4] on (control step 3): diverged there, one event, no collision-free steps."""
    q = trajectory()
    q[4:, column] = np.nan
    log = log_of(q)
    finite = log_of(trajectory())
    assert not bool(finite.diverged) and int(finite.steps) == T and int(finite.collision_events) == 0
    assert bool(log.diverged) and bool(log.nonfinite) and not bool(log.success)
    assert int(log.steps) == 4  # steps 0..3, the one that went non-finite with them
    assert int(log.collision_events) == 1 and float(log.collision_ratio) == pytest.approx(1 / 4)
    np.testing.assert_array_equal(np.asarray(log.moved), np.arange(T) == 3)
    qpos = np.asarray(log.qpos)
    assert np.all(np.isfinite(qpos))
    np.testing.assert_array_equal(qpos[:4], q[:4])
    np.testing.assert_array_equal(qpos[4:], np.broadcast_to(q[3], (T - 3, 8)))
    assert float(log.final_distance) == pytest.approx(0.3 - 0.06, abs=1e-6)  # at qpos[3]
    assert int(log.nan_count) == 2 + 1 and int(finite.nan_count) == 2


def test_a_non_finite_state_is_no_success_and_one_after_success_does_not_count():
    """The target reaches the goal (x = 0.08) in control step 3 (qpos[4])."""
    goal = jnp.array([0.08, 0.0])
    q = trajectory()
    q[5:, 2] = np.nan  # non-finite from step 4, after the success
    done = log_of(q, goal, 0.005)
    assert bool(done.success) and int(done.steps) == 4
    assert not bool(done.diverged) and not bool(done.nonfinite) and int(done.nan_count) == 2
    assert int(done.collision_events) == 0 and np.all(np.isfinite(np.asarray(done.qpos)))
    q = trajectory()
    q[4, 0] = np.nan  # the robot blew up in step 3, in which the target reached the goal
    blown = log_of(q, goal, 0.005)
    assert not bool(blown.success) and bool(blown.diverged) and int(blown.steps) == 4


def test_cut_episode_of_a_non_finite_log():
    """A budget past the step that went non-finite keeps the divergence; a shorter one has none."""
    q = trajectory()
    q[4:, 5] = np.nan
    log = log_of(q)
    names = ("success", "steps", "collision_events", "collision_ratio", "final_distance",
             "nan_count", "diverged", "nonfinite")  # fmt: skip
    for end in (3, 4, T):  # before, with and after the step that went non-finite
        cut = cut_episode(log, GOAL, 0.01, OQ, end)
        want = log_of(q[: end + 1])  # the raw trajectory of budget ``end``
        assert bool(cut.diverged) == (end >= 4), end
        for name in names:
            assert np.asarray(getattr(cut, name)) == np.asarray(getattr(want, name)), (end, name)
        np.testing.assert_array_equal(np.asarray(cut.qpos), np.asarray(want.qpos))


def test_rows_are_json_and_a_non_finite_episode_is_never_collision_free():
    """Rows, the report and recall read a non-finite episode as diverged and colliding.

    Three episodes toward a goal at x = 0.1: finite (a success in step 4), non-finite from
    step 3 on, and one whose goal is not finite (a final distance that JSON cannot hold).
    """
    goal = jnp.array([0.1, 0.0])
    q = trajectory()
    logs = [log_of(q, goal, 0.005), log_of(np.where(np.arange(T + 1)[:, None] >= 4, np.nan, q), goal, 0.005),
            log_of(q, jnp.array([np.nan, 0.0]))]  # fmt: skip
    batch = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *logs)
    fake = types.SimpleNamespace(object_qpos=OQ, robot_qpos=np.array([0, 1]), num_objects=2,
                                 template=("pusher", ("a", "b")), order=(0, 1))  # fmt: skip
    rows = [json.loads(json.dumps(episode_row({"scene": k, "seed": 0}, "m", "ideal", batch, k, fake, 0.0),
                                  allow_nan=False)) for k in range(3)]  # fmt: skip
    assert "diverged" not in rows[0] and rows[1]["diverged"] is True and "diverged" not in rows[2]
    assert rows[0]["success"] is True and rows[1]["success"] is False
    assert rows[0]["final_distance"] == pytest.approx(0.0, abs=1e-6)
    assert rows[1]["final_distance"] == pytest.approx(0.04, abs=1e-6)  # at qpos[3]
    assert rows[2]["final_distance"] is None
    assert rows[1]["collision_ratio"] == pytest.approx(1 / 4)
    summary = report_summary(rows, ["m"])["m"]
    assert summary["diverged"] == 1
    assert summary["final_distance_mean"] == pytest.approx(0.02, abs=1e-6)  # of the two finite
    assert summarize_method(rows[:1])["final_distance_mean"] == rows[0]["final_distance"]
    ratios, success = [r["collision_ratio"] for r in rows], [r["success"] for r in rows]
    assert recall_at(ratios, (0, 30)) == {"recall@0": 2 / 3, "recall@30": 1.0}
    assert recall_at(ratios, (0, 5, 30, 100), success) == {  # the finite success only
        "recall@0": 1 / 3, "recall@5": 1 / 3, "recall@30": 1 / 3, "recall@100": 1 / 3}  # fmt: skip


# --------------------------------------------------------------------------- engines


def test_the_mjx_episode_diverges_at_its_non_finite_state(scanned):
    assert np.asarray(scanned.diverged).tolist() == [True, False]
    assert np.asarray(scanned.nonfinite).tolist() == [True, False]
    assert not np.any(np.asarray(scanned.success))
    assert int(scanned.steps[0]) == NAN_STEP + 1 and int(scanned.steps[1]) == T
    assert int(scanned.collision_events[0]) >= 1 and float(scanned.collision_ratio[0]) > 0
    qpos = np.asarray(scanned.qpos)
    assert np.all(np.isfinite(qpos)) and np.isfinite(float(scanned.final_distance[0]))
    # Up to the NaN action, the episode is the finite one beside it, bit for bit; then frozen.
    np.testing.assert_array_equal(qpos[0, : NAN_STEP + 1], qpos[1, : NAN_STEP + 1])
    np.testing.assert_array_equal(qpos[0, NAN_STEP + 1 :],
                                  np.broadcast_to(qpos[0, NAN_STEP], (T - NAN_STEP, qpos.shape[-1])))  # fmt: skip
    assert np.all(np.asarray(scanned.actions[0, NAN_STEP + 1 :]) == 0)
    assert int(scanned.nan_count[0]) == 1 and int(scanned.nan_count[1]) == 0


def _velocity_world(model, data, ctrl, substeps):
    """A stand-in for MJX's control step: the robot's qvel[0] is ctrl[0]; qpos moves when finite."""
    v = ctrl[0]
    return data.replace(qvel=data.qvel.at[0].set(v),
                        qpos=data.qpos.at[0].add(0.1 * jnp.where(jnp.isfinite(v), v, 0.0)))  # fmt: skip


def test_the_mjx_host_world_diverges_at_a_non_finite_qvel(compiled, planner, inputs):
    """MjxWorld in the host loop: a NaN qvel alone (its qpos finite) is a non-finite state."""
    params, keys = inputs
    worlds = [MjxWorld(scene_params(compiled), planner.spec.substeps, physics=_velocity_world)
              for _ in range(2)]  # fmt: skip
    logs = run_host_episodes(planner, worlds, T, keys, params)
    assert worlds[0].nonfinite and worlds[0].diverged and not worlds[1].diverged
    assert np.all(np.isfinite(np.asarray(worlds[0].data.qpos)))
    assert np.asarray(logs.diverged).tolist() == [True, False]
    assert np.asarray(logs.nonfinite).tolist() == [True, False]
    assert not np.any(np.asarray(logs.success))
    assert np.asarray(logs.steps).tolist() == [NAN_STEP + 1, T]
    assert int(logs.collision_events[0]) == 1 and int(logs.collision_events[1]) == 0
    qpos = np.asarray(logs.qpos)
    np.testing.assert_array_equal(qpos[0, : NAN_STEP + 1], qpos[1, : NAN_STEP + 1])
    np.testing.assert_array_equal(qpos[0, NAN_STEP + 1 :],
                                  np.broadcast_to(qpos[0, NAN_STEP], (T - NAN_STEP, qpos.shape[-1])))  # fmt: skip
    np.testing.assert_allclose(qpos[1, :, 0], -0.3 + 0.03 * np.arange(T + 1), atol=1e-6)
    worlds[0].reset()
    assert not worlds[0].diverged


def test_the_c_world_diverges_at_its_non_finite_state(compiled, planner, inputs):
    """C MuJoCo zeroes a NaN control; a timestep of 1e200 from step 3 on overflows its state.

    MuJoCo resets a non-finite state at its next physics step (``world_resets``), but the
    control step's last physics step leaves it: the world is ``nonfinite``.
    """
    params, _ = inputs
    keys = jnp.array([[0, NEVER]] * 2, jnp.uint32)
    n = planner.spec.substeps

    def worlds():
        return [PerturbedWorld(compiled, np.random.default_rng(5), n) for _ in range(2)]

    def blow_up(world, obs):
        calls.append(1)
        if len(calls) == NAN_STEP + 1:
            world.model.opt.timestep = 1e200
        return obs

    calls = []
    ref = run_host_episodes(planner, worlds(), T, keys, params)
    ws = worlds()
    logs = run_host_episodes(planner, ws, T, keys, params, on_step=[blow_up, lambda w, o: o])
    assert ws[0].nonfinite and ws[0].diverged and not ws[1].diverged and not bool(ref.diverged[0])
    assert np.asarray(logs.diverged).tolist() == [True, False]
    assert np.asarray(logs.nonfinite).tolist() == [True, False]
    assert not bool(logs.success[0]) and int(logs.steps[0]) == NAN_STEP + 1
    assert int(logs.collision_events[0]) >= 1 and int(logs.nan_count[0]) == 1
    qpos, want = np.asarray(logs.qpos), np.asarray(ref.qpos)
    assert np.all(np.isfinite(qpos))
    np.testing.assert_array_equal(qpos[:, : NAN_STEP + 1], want[:, : NAN_STEP + 1])
    np.testing.assert_array_equal(qpos[1], want[1])  # the other world of the batch: untouched
    np.testing.assert_array_equal(qpos[0, NAN_STEP + 1 :],
                                  np.broadcast_to(qpos[0, NAN_STEP], (T - NAN_STEP, qpos.shape[-1])))  # fmt: skip
    row = episode_row({"scene": 0, "seed": 0}, "m", "perturbed", logs, 0, compiled, 0.0)
    assert "diverged" not in row  # a host world's row takes it from world_fields
    json.dumps(row, allow_nan=False)
    ws[0].reset()
    assert not ws[0].nonfinite and not ws[0].diverged
