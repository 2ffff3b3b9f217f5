"""RMPC's escape from a stall at the hand-over (``escape_after``, the RC car).

The counter (:func:`rmpc_jax.planners.escape.stall_count`) against hand-worked cases, and
the planner against plain RMPC: for M steps after N still ones its step is plain RMPC with
``line_gate`` pinned at 0 and ``stage_distance`` at ``escape_stage`` for every sample (the
same draws of the other weights, the same key); before and after them it is not. Two
planners are compiled (C look-ahead, K = 4, H = 4).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scene_dicts import make_scene

from rmpc_jax import rmp
from rmpc_jax.planners import Observation, make_planner, observe, scene_params
from rmpc_jax.planners.escape import ESCAPE_MOVED, ESCAPE_NEAR, stall_count
from rmpc_jax.planners.rmpc import RmpcState
from rmpc_jax.scene import Scene, compile_scene

K, H, N, M = 4, 4, 2, 2
STAGE = 0.2
I_STAGE = rmp.WEIGHT_NAMES.index("stage_distance")
I_GATE = rmp.WEIGHT_NAMES.index("line_gate")


def car_scene(robot=(-0.4, 0.05, 0.6)) -> Scene:
    """A box at the origin, the goal 0.5 m along +x, the car behind it turned 34 deg away."""
    box = {"category": "box", "size": [0.08, 0.12, 0.08], "x": 0.0, "y": 0.0}
    return make_scene("rccar", robot, [box], goal=(0.5, 0.0), workspace=((-1.5, 1.5), (-1.0, 1.0)))


@pytest.fixture(scope="module")
def car():
    return compile_scene(car_scene())


def moved(obs: Observation, c, target=(0.0, 0.0), robot=None) -> Observation:
    q = obs.qpos.at[c.object_qpos[0][:2]].set(jnp.asarray(target, jnp.float32))
    if robot is not None:
        q = q.at[c.robot_qpos[:2]].set(jnp.asarray(robot, jnp.float32))
    return Observation(q, obs.qvel)


def test_stall_counter(car):
    """The count: 0 when the target moves or the robot is away, up by one while it is near.

    With a window (N, M) it runs M more steps from N wherever the robot is, then from 0 again.
    """
    spec = make_planner(car, "rmp").spec
    count = jax.jit(lambda obs, anchor, still, n, m: stall_count(spec, obs, anchor, still, (n, m)),
                    static_argnums=(3, 4))  # fmt: skip
    obs0 = observe(car)
    anchor, still = count(obs0, jnp.full(2, jnp.inf), jnp.int32(7), 0, 0)  # the first observation
    assert int(still) == 0 and np.allclose(anchor, [0.0, 0.0])
    for n in (1, 2, 3):
        anchor, still = count(obs0, anchor, still, 0, 0)
        assert int(still) == n
    # The target creeps by less than ESCAPE_MOVED: still; by more: moved, anchor follows.
    anchor, still = count(moved(obs0, car, (0.6 * ESCAPE_MOVED, 0.0)), anchor, still, 0, 0)
    assert int(still) == 4 and np.allclose(anchor, [0.0, 0.0])
    anchor, still = count(moved(obs0, car, (1.5 * ESCAPE_MOVED, 0.0)), anchor, still, 0, 0)
    assert int(still) == 0 and np.allclose(anchor, [1.5 * ESCAPE_MOVED, 0.0])
    # Away from the target (control point beyond ESCAPE_NEAR) the count does not run ...
    far = moved(obs0, car, (1.5 * ESCAPE_MOVED, 0.0), robot=(-ESCAPE_NEAR - 0.1, 0.0))
    assert int(count(far, anchor, jnp.int32(5), 0, 0)[1]) == 0
    assert int(count(far, anchor, jnp.int32(5), 6, 3)[1]) == 0
    # ... unless it escapes (a count of N or more), for M steps in all, then from 0.
    assert int(count(far, anchor, jnp.int32(6), 6, 3)[1]) == 7
    assert int(count(far, anchor, jnp.int32(8), 6, 3)[1]) == 0
    assert int(count(moved(obs0, car, (1.5 * ESCAPE_MOVED, 0.0)), anchor, jnp.int32(8), 6, 3)[1]) == 0


def test_escape_is_rmpc_with_the_push_off_and_the_staging_pinned_for_m_steps(car):
    """For M steps from a count of N the escape is RMPC with the push off and the staging pinned.

    Steps with a count below N act unlike RMPC with ``line_gate`` 0 and ``stage_distance``
    0.2 m; the M steps from a count of N act exactly like it, with the same key; then the count
    starts again; when the target moves it is 0.
    """
    escape = make_planner(car, "rmpc", samples=K, horizon=H, backend="c", search="sample",
                          escape_after=N, escape_steps=M, escape_stage=STAGE)  # fmt: skip
    ranges = np.array(rmp.DEFAULT_RANGES)
    ranges[I_STAGE], ranges[I_GATE] = STAGE, 0.0
    pinned = make_planner(car, "rmpc", samples=K, horizon=H, backend="c", search="sample",
                          ranges=ranges)  # fmt: skip
    params, obs, key = scene_params(car), observe(car), jax.random.PRNGKey(2)
    s_esc = escape.init(key, params)
    s_pin = pinned.init(key, params)
    s_pin = RmpcState(**{**vars(s_pin), "mean": s_pin.mean.at[I_STAGE].set(STAGE).at[I_GATE].set(0.0)})
    step_esc, step_pin = jax.jit(escape.step), jax.jit(pinned.step)
    counts = []
    for _ in range(N + M + 2):
        u_esc, s_esc = step_esc(s_esc, obs)
        u_pin, s_pin = step_pin(s_pin, obs)
        np.testing.assert_array_equal(np.asarray(s_esc.key), np.asarray(s_pin.key))
        counts.append(int(s_esc.still))
        if N <= counts[-1] < N + M:
            np.testing.assert_allclose(np.asarray(u_esc), np.asarray(u_pin), rtol=0, atol=1e-6)
        else:
            assert np.abs(np.asarray(u_esc) - np.asarray(u_pin)).max() > 1e-3, counts
    assert counts == [0, 1, 2, 3, 0, 1]  # the first observation sets the anchor
    u_esc, s_esc = step_esc(s_esc, moved(obs, car, (0.02, 0.0)))
    assert int(s_esc.still) == 0


def test_hold_keeps_the_drawn_weights_not_the_escapes(car):
    """With ``hold``, an escaping step acts with ``line_gate`` 0, but the held weights keep theirs.

    The car is near the still target for N steps; at the escaping steps every sample has the
    gate at 0, and the weights held for the next step are the drawn ones (the defaults here:
    row 0 and the held row 1 are both the defaults while hold = 1e3 keeps row 1 or the
    returns tie).
    """
    planner = make_planner(car, "rmpc", samples=K, horizon=H, backend="c", search="sample",
                           escape_after=N, escape_steps=M, escape_stage=STAGE, hold=1e3)  # fmt: skip
    state, obs = planner.init(jax.random.PRNGKey(2), scene_params(car)), observe(car)
    step = jax.jit(planner.step)
    default = np.asarray(rmp.default_weights())
    for _ in range(N + M):
        _, state = step(state, obs)
        assert int(state.last_best) in (0, 1)
        np.testing.assert_array_equal(np.asarray(state.held), default)
    assert int(state.still) == N + M - 1  # the last steps escaped


def test_keep_best_keeps_the_drawn_weights_not_the_escapes(car):
    """With ``keep_best``, the next draw's mean is the winner as drawn, not as the escape ran it.

    ``line_gate`` and ``stage_distance`` are not sampled (every drawn row has the defaults'),
    so a mean with the escape's gate 0 or stage would come only from an escaping step's rows.
    """
    planner = make_planner(car, "rmpc", samples=K, horizon=H, backend="c", search="sample",
                           escape_after=N, escape_steps=M, escape_stage=STAGE, keep_best=True)  # fmt: skip
    state, obs = planner.init(jax.random.PRNGKey(2), scene_params(car)), observe(car)
    step = jax.jit(planner.step)
    default = np.asarray(rmp.default_weights())
    gate, stage = rmp.WEIGHT_NAMES.index("line_gate"), rmp.WEIGHT_NAMES.index("stage_distance")
    for _ in range(N + M):
        _, state = step(state, obs)
        mean = np.asarray(state.mean)
        assert mean[gate] == default[gate] and mean[stage] == default[stage]
    assert int(state.still) == N + M - 1  # the last steps escaped


@pytest.mark.parametrize(
    ("config", "field"),
    [
        (dict(escape_after=-1), "escape_after: must be an integer"),
        (dict(escape_after=True), "escape_after: must be an integer"),
        (dict(escape_after=5, escape_stage=-0.1), "escape_stage: must be a number"),
        (dict(escape_after=5, escape_steps=0), "escape_steps: must be a positive integer"),
        (dict(escape_after=5, search="cem"), "escape_after: only for search='sample'"),
    ],
)
def test_bad_escape_settings_name_the_field(car, config, field):
    with pytest.raises(ValueError, match=field):
        make_planner(car, "rmpc", samples=K, horizon=H, backend="c", **config)


def test_the_escape_needs_the_pose_approach(car):
    """The car's study default is on; without the pose approach it is left out, not an error."""
    from rmpc_jax.planners import STUDY

    assert STUDY["rccar"].escape_after > 0
    make_planner(car, "rmpc", samples=K, horizon=H, backend="c", pose_approach=False)
    with pytest.raises(ValueError, match="escape_after: only for a robot with the pose approach"):
        make_planner(car, "rmpc", samples=K, horizon=H, backend="c", search="sample",
                     pose_approach=False, escape_after=5)  # fmt: skip
