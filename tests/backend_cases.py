"""The cases that compare a look-ahead backend with MJX-JAX (tests/test_c_backend.py, test_warp_lookahead.py).

Two pusher scenes of one template, the robot placed free or touching the target, a jitted
look-ahead per backend over the same K weight samples, and the returns' comparison.
"""

import jax
import jax.numpy as jnp
import numpy as np
from scene_dicts import make_scene

from rmpc_jax import rmp
from rmpc_jax.physics import rollout
from rmpc_jax.planners import Observation, observe, scene_params
from rmpc_jax.planners.base import controller, make_spec, rmp_policy, start_data, task
from rmpc_jax.scene import Scene, compile_scene

K, H = 6, 5
# m of return: in contact MJX and C MuJoCo solve the push differently (MJX in float64 is as
# far from C as in float32: the target's yaw parts by ~5e-3 rad over H = 5); measured 4.4e-4.
# MuJoCo Warp and MJX-JAX are two float32 engines solving the same contacts: the same bound.
MJX_TOLERANCE = 2e-3


def small_scene(target="sugar_box", obstacles=((0.25, 0.05),), **target_overrides) -> Scene:
    """The target at the origin, cans at ``obstacles``, the goal 0.5 m along +x."""
    cans = [{"category": "tomato_soup_can", "x": x, "y": y} for x, y in obstacles]
    objects = [{"category": target, "x": 0.0, "y": 0.0, "yaw": 0.0, **target_overrides}, *cans]
    return make_scene("pusher", (-0.3, 0.3, 0.0), objects, goal=(0.5, 0.0), workspace=((-0.6, 0.9), (-0.6, 0.6)))


def scene_pair():
    """Two compiled scenes of one template: other masses, sizes, frictions and poses."""
    a = compile_scene(small_scene())
    b = compile_scene(small_scene("cracker_box", ((0.3, -0.08),), mass=0.3, friction=0.8))
    assert a.template == b.template
    return a, b


def at(compiled, robot_xy) -> Observation:
    """The scene's initial observation with the robot moved to ``robot_xy``."""
    obs = observe(compiled)
    return Observation(obs.qpos.at[compiled.robot_qpos[:2]].set(jnp.asarray(robot_xy)), obs.qvel)


def behind_target(compiled) -> tuple[float, float]:
    """A robot position touching the target's -x face: the field pushes from the first step."""
    hx = float(compiled.arrays.shapes[0, 0])
    return (-hx - float(compiled.arrays.robot_half[0]) - 0.003, 0.0)


def lookahead_of(compiled, physics, model, horizon: int = H, **lookahead_args):
    """``(params, obs) -> Trajectory``, not jitted: ``horizon`` steps of K samples (key 1, the default first).

    Args:
      compiled: the scene whose spec (robot, substeps) the look-ahead takes.
      physics: the backend's physics step.
      model: ``params -> `` the planning model that the backend steps.
      horizon: control steps.
      **lookahead_args: more arguments of :func:`rmpc_jax.physics.rollout.lookahead`.
    """
    spec = make_spec(compiled)
    w = rmp.sample_weights(jax.random.PRNGKey(1), K, include_default=True)

    def f(params, obs):
        return rollout.lookahead(
            rollout.LookaheadConfig(horizon, spec.substeps, physics=physics), model(params),
            start_data(params, obs), rmp_policy(spec, params.arrays), controller(spec), w,
            task(spec, params.arrays), **lookahead_args,
        )  # fmt: skip

    return f


def assert_push_returns_match(lookaheads, backend: str, compiled) -> None:
    """The robot touching the target: ``backend``'s K returns within :data:`MJX_TOLERANCE` of MJX's.

    ``lookaheads`` maps ``"mjx"`` and ``backend`` to jitted ``(params, obs) -> Trajectory``
    (:func:`lookahead_of`); the returns must also rank the samples, and no rollout go
    non-finite.
    """
    params, obs = scene_params(compiled), at(compiled, behind_target(compiled))
    reference, traj = lookaheads["mjx"](params, obs), lookaheads[backend](params, obs)
    np.testing.assert_allclose(np.asarray(traj.returns), np.asarray(reference.returns),
                               atol=MJX_TOLERANCE, rtol=0)  # fmt: skip
    assert np.ptp(np.asarray(traj.returns)) > 10 * MJX_TOLERANCE  # the returns rank the samples
    assert not np.any(np.asarray(traj.nan)) and not np.any(np.asarray(reference.nan))
