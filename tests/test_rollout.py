"""The look-ahead and the paper's reward, against NumPy and closed-form answers.

One look-ahead is compiled (with and without reward shaping, in one jitted call). It steps
C MuJoCo (``rmpc_jax.physics.c``): the reward, the returns, the shaping and the terminal
value do not depend on the physics, and the MJX physics is tested against C MuJoCo in
``tests/test_c_backend.py``; the C look-ahead compiles in a third of the MJX one's time.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rmpc_jax import rmp
from rmpc_jax.physics import rollout
from rmpc_jax.physics.c import CPhysics
from rmpc_jax.planners import observe, scene_params
from rmpc_jax.planners.base import controller, make_spec, rmp_policy, start_data, task
from rmpc_jax.scene import Scene, compile_scene

# float32 arithmetic on poses of order 1 m, and the reward's sqrt(x + 1e-12) - 1e-6
# smoothing of each obstacle's displacement norm (at most 1e-6 per obstacle).
REWARD_TOL = 1e-5


def np_reward(prev, cur, goal, radii):
    """The paper's reward in float64: (d_prev - d_cur) - sum_{i>0} ||(dx, dy, rho_i wrap(dyaw))||."""
    prev, cur = np.asarray(prev, np.float64), np.asarray(cur, np.float64)
    d_prev = np.linalg.norm(prev[0, :2] - goal)
    d_cur = np.linalg.norm(cur[0, :2] - goal)
    delta = cur[1:] - prev[1:]
    dyaw = (delta[:, 2] + np.pi) % (2 * np.pi) - np.pi
    disp = np.stack([delta[:, 0], delta[:, 1], np.asarray(radii[1:]) * dyaw], axis=-1)
    return (d_prev - d_cur) - np.sum(np.linalg.norm(disp, axis=-1))


def test_reward_matches_numpy():
    rng = np.random.default_rng(0)
    goal = np.array([0.4, -0.2])
    radii = np.array([0.08, 0.05, 0.04, 0.06])
    fn = jax.jit(rollout.reward)
    for _ in range(20):
        prev = rng.uniform(-0.5, 0.5, (4, 3)) * np.array([1, 1, 6])
        cur = prev + rng.normal(0, 0.02, (4, 3)) * np.array([1, 1, 5])
        i = rng.integers(1, 4)
        cur[i] = prev[i]  # an obstacle at rest (the smoothed norm's kink)
        got = float(fn(jnp.asarray(prev, jnp.float32), jnp.asarray(cur, jnp.float32),
                       jnp.asarray(goal, jnp.float32), jnp.asarray(radii, jnp.float32)))  # fmt: skip
        assert got == pytest.approx(np_reward(prev, cur, goal, radii), abs=REWARD_TOL)


def test_reward_closed_form_cases():
    goal = jnp.array([1.0, 0.0])
    radii = jnp.array([0.1, 0.05])
    still = jnp.array([[0.0, 0.0, 0.0], [0.5, 0.5, 3.1]])
    # The target moves 0.1 m straight at the goal, the obstacle stays: r = 0.1.
    moved = still.at[0, 0].set(0.1)
    assert float(rollout.reward(still, moved, goal, radii)) == pytest.approx(0.1, abs=REWARD_TOL)
    # The obstacle turns from 3.1 rad across +-pi to -3.1 rad: 0.083 rad the short way,
    # costing its rim's arc 0.05 * 0.083 m, not 6.2 rad's worth.
    turned = still.at[1, 2].set(-3.1)
    arc = 0.05 * (2 * np.pi - 6.2)
    assert float(rollout.reward(still, turned, goal, radii)) == pytest.approx(-arc, abs=REWARD_TOL)
    # Pushed 3 cm sideways while the target backs off 0.1 m: r = -0.1 - 0.03.
    both = still.at[0, 0].set(-0.1).at[1, 1].add(0.03)
    assert float(rollout.reward(still, both, goal, radii)) == pytest.approx(-0.13, abs=REWARD_TOL)
    # The disturbance weight w scales the obstacles' term only: r = -0.1 - w 0.03.
    for w in (0.0, 4.0):
        got = float(rollout.reward(still, both, goal, radii, disturbance=w))
        assert got == pytest.approx(-0.1 - w * 0.03, abs=REWARD_TOL)


def test_discounted_return_matches_numpy():
    r = np.random.default_rng(1).normal(size=(5, 7)).astype(np.float32)  # (K, H)
    for gamma in (1.0, 0.95, 0.5):
        want = np.sum(r * gamma ** np.arange(7), axis=1)
        got = np.asarray(jax.vmap(lambda x, g=gamma: rollout.discounted_return(x, g))(jnp.asarray(r)))
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)


@pytest.fixture(scope="module")
def pushing():
    """The pusher 1.5 cm behind a sugar box, a soup can 12 cm to the box's side."""
    return compile_scene(
        Scene.from_dict(
            {
                "version": 1,
                "workspace": {"x": [-0.6, 0.9], "y": [-0.6, 0.6]},
                "robot": {"kind": "pusher", "x": -0.09, "y": 0.0, "yaw": 0.0},
                "objects": [
                    {"category": "sugar_box", "x": 0.0, "y": 0.0, "yaw": 0.0},
                    {"category": "tomato_soup_can", "x": 0.05, "y": 0.16},
                ],
                "target": 0,
                "goal": {"x": 0.5, "y": 0.0, "tolerance": 0.05},
            }
        )
    )


@pytest.mark.parametrize(
    ("config", "field"),
    [
        (dict(horizon=0), "horizon"),
        (dict(horizon=2.0), "horizon"),
        (dict(horizon=3, substeps=True), "substeps"),
        (dict(horizon=3, gamma=1.5), "gamma"),
        (dict(horizon=3, gamma="0.9"), "gamma"),
        (dict(horizon=3, batch_size=0), "batch_size"),
        (dict(horizon=3, disturbance=-1.0), "disturbance"),
        (dict(horizon=3, physics=None), "physics"),
    ],
)
def test_lookahead_config_names_the_bad_field(config, field):
    with pytest.raises(ValueError, match=f"^{field}: "):
        rollout.LookaheadConfig(**config)
    rollout.LookaheadConfig(3, 2, 1.0, 4, 0.0)  # the bounds themselves are valid

@pytest.fixture(scope="module")
def lookaheads(pushing):
    """K = 4 RMPflow rollouts (the last with NaN weights): plain and terminal-valued, shaped."""
    spec, params = make_spec(pushing), scene_params(pushing)
    K, H, gamma = 3, 6, 0.9
    w = rmp.sample_weights(jax.random.PRNGKey(1), K, include_default=True)
    w = jnp.concatenate([w, jnp.full((1, w.shape[1]), jnp.nan)])  # a rollout gone non-finite
    rq = spec.rq()
    phi = lambda qpos, qvel: -jnp.sum(qpos[rq][:2] ** 2)  # noqa: E731  (a qpos-only potential)
    value = lambda qpos, qvel: 2.0 * qpos[rq][0] - qpos[rq][1]  # noqa: E731  (a terminal value)

    @jax.jit
    def both(w):
        config = rollout.LookaheadConfig(H, spec.substeps, gamma, physics=physics)
        args = (config, params.lookahead_model()[0], start_data(params, observe(pushing)),
                rmp_policy(spec, params.arrays), controller(spec), w, task(spec, params.arrays))  # fmt: skip
        return rollout.lookahead(*args, terminal=value), rollout.lookahead(*args, potential=phi)

    physics = CPhysics(pushing.lookahead_mj_model)

    plain, shaped = both(w)
    return spec, H, gamma, plain, shaped


def test_lookahead_rewards_and_returns_follow_its_own_trajectory(pushing, lookaheads):
    """Each r_t recomputed in NumPy from the logged poses; R = sum_j gamma^j r_j."""
    spec, H, gamma, plain, _ = lookaheads
    a = pushing.arrays
    goal, radii = np.asarray(a.goal, np.float64), np.asarray(a.radii, np.float64)
    objs0 = np.asarray(observe(pushing).qpos)[spec.oq()]  # (N, 3)
    objects = np.asarray(plain.objects)  # (K, H, N, 3)
    rewards = np.asarray(plain.rewards)  # (K, H)
    assert objects.shape == (4, H, 2, 3) and rewards.shape == (4, H)
    for k in range(3):
        path = np.concatenate([objs0[None], objects[k]], axis=0)  # (H + 1, N, 3)
        want = [np_reward(path[t], path[t + 1], goal, radii) for t in range(H)]
        np.testing.assert_allclose(rewards[k], want, atol=REWARD_TOL)
    np.testing.assert_allclose(np.asarray(plain.returns[:3]),
                               np.sum(rewards[:3] * gamma ** np.arange(H), axis=1), rtol=1e-5, atol=1e-6)  # fmt: skip
    assert np.max(np.abs(rewards[:3])) > 1e-3, "nothing was pushed: the check above is vacuous"
    np.testing.assert_array_equal(np.asarray(plain.first_action), np.asarray(plain.actions[:, 0]))
    # The non-finite rollout never wins and is counted.
    assert np.asarray(plain.nan).tolist() == [False, False, False, True]
    assert float(plain.returns[3]) == -np.inf and np.all(np.isfinite(np.asarray(plain.returns[:3])))


def test_shaping_adds_the_telescoped_potential_to_the_returns(pushing, lookaheads):
    """Potential-based shaping: R' = R + gamma^H Phi(s_H) - Phi(s_0), per rollout."""
    spec, H, gamma, plain, shaped = lookaheads
    np.testing.assert_array_equal(np.asarray(shaped.rewards), np.asarray(plain.rewards))
    end = np.asarray(plain.robot[:3, -1, :2], np.float64)  # (K, 2) robot x, y after H steps
    start = np.asarray(observe(pushing).qpos)[np.asarray(spec.rq())][:2]
    expect = np.asarray(plain.returns[:3]) - gamma**H * np.sum(end**2, axis=1) + np.sum(start**2)
    np.testing.assert_allclose(np.asarray(shaped.returns[:3]), expect, rtol=1e-5, atol=1e-6)
    assert np.ptp(np.asarray(shaped.returns[:3]) - np.asarray(plain.returns[:3])) > 1e-4  # it ranks
    assert float(shaped.returns[3]) == -np.inf


def test_terminal_value_is_of_the_last_state_and_leaves_the_returns(pushing, lookaheads):
    """``terminal`` is V(s_H) per rollout, 0 without one, -inf where non-finite."""
    spec, H, gamma, plain, shaped = lookaheads
    # plain has V = 2 x - y of the robot; its returns are the paper's (checked above).
    end = np.asarray(plain.robot[:3, -1, :2], np.float64)  # (K, 2) robot x, y after H steps
    got = np.asarray(plain.terminal[:3])
    np.testing.assert_allclose(got, 2.0 * end[:, 0] - end[:, 1], rtol=1e-6, atol=1e-6)
    assert np.ptp(got) > 1e-4  # the rollouts end apart: a ranking by it means something
    assert float(plain.terminal[3]) == -np.inf
    np.testing.assert_array_equal(np.asarray(shaped.terminal), [0.0, 0.0, 0.0, -np.inf])
