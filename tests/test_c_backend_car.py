"""The RC car's control steps in C MuJoCo (``backend="c"``) against MJX.

The car's rear-axle actuators are site transmissions: their velocity derivative couples the
slides and the hinge of its planar base, which C MuJoCo's ``implicitfast`` drops (the
mass matrix is diagonal there), so the C look-ahead steps such a model with ``implicit``
(``rmpc_jax.physics.c``, "Integrator"). These tests drive one open-loop sequence of
``(v, delta)`` commands through both engines, a control step at a time.
"""

import copy

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from scene_dicts import make_scene

from rmpc_jax.physics import rollout
from rmpc_jax.physics.c import CPhysics, drops_coupling
from rmpc_jax.physics.mjx import physics_step
from rmpc_jax.robots.rccar import RcCar
from rmpc_jax.scene import Scene, compile_scene

SUBSTEPS = rollout.DEFAULT_SUBSTEPS
# m, rad: float32 MJX against float64 C on the free drive (measured 4.9e-7 over 50 steps).
_FREE_TOLERANCE = 1e-5
# With the box on the bumper the two contact solvers part slowly (the pusher's look-ahead
# returns agree to 4.4e-4 m, tests/test_c_backend.py). Measured over the 3 s push: positions
# 2.4e-3 m, the box's yaw 7.4e-3 rad; with C's own implicitfast 1.9e-2 m and 6.2e-2 rad.
_PUSH_TOLERANCE = 5e-3  # m
_PUSH_YAW_TOLERANCE = 2e-2  # rad
# rad: what C MuJoCo's own implicitfast loses on the free drive (measured 0.037 rad).
_IMPLICITFAST_YAW_ERROR = 0.02

# (v, delta): straight, full lock left, a flip to full lock right, a stop, reverse.
DRIVE = (
    [(0.2, 0.0)] + [(0.4, 0.0)] * 9 + [(0.4, 0.5)] * 10 + [(0.4, -0.5)] * 10
    + [(0.2, -0.5), (0.0, 0.0), (-0.2, 0.3)] + [(-0.4, 0.3)] * 17
)  # fmt: skip
# Straight into the box 0.3 m ahead, then steering with it on the bumper.
PUSH = [(0.2, 0.0)] + [(0.3, 0.0)] * 14 + [(0.3, 0.2)] * 15


def car_scene(objects) -> Scene:
    return make_scene("rccar", (-0.45, 0.0, 0.3), objects, goal=(1.0, 0.0), workspace=((-1.0, 1.5), (-1.0, 1.0)))


@pytest.fixture(scope="module")
def scenes():
    far = [{"category": "box", "size": [0.08, 0.12, 0.08], "x": 1.2, "y": 0.8}]
    box = [{"category": "box", "size": [0.08, 0.12, 0.08], "x": -0.1, "y": 0.11, "yaw": 0.3}]
    return {"free": compile_scene(car_scene(far)), "push": compile_scene(car_scene(box))}


def ctrls(compiled, commands) -> jax.Array:
    """(T, nu) controls of the ``(v, delta)`` commands."""
    p = compiled.robot_params
    u = [(v, d, 0.0, v * np.tan(d) / p.wheelbase) for v, d in commands]
    return jax.vmap(lambda a: RcCar.action_to_ctrl(p, a))(jnp.asarray(u, jnp.float32))


def c_implicitfast(compiled, commands) -> np.ndarray:
    """(T, nq) qpos of C MuJoCo's own ``implicitfast`` (``mj_step`` on the scene's model)."""
    m = copy.copy(compiled.mj_model)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    d = mujoco.MjData(m)
    d.qpos[:] = np.asarray(compiled.mjx_data.qpos)
    q = []
    for u in np.asarray(ctrls(compiled, commands)):
        d.ctrl[:] = u
        mujoco.mj_step(m, d, nstep=SUBSTEPS)
        q.append(d.qpos.copy())
    return np.array(q)


def drive(compiled, physics, commands) -> np.ndarray:
    """(T, nq) qpos after each control step."""

    def body(d, ctrl):
        d = physics(compiled.mjx_model, d, ctrl, SUBSTEPS)
        return d, d.qpos

    _, q = jax.jit(lambda d, c: jax.lax.scan(body, d, c))(compiled.mjx_data,
                                                          ctrls(compiled, commands))  # fmt: skip
    return np.asarray(q)


def test_the_car_model_is_stepped_with_implicit_in_c(scenes):
    from rmpc_jax.scene import random_scene

    assert drops_coupling(scenes["free"].mj_model)
    assert not drops_coupling(compile_scene(random_scene(0, num_objects=3)).mj_model)  # pusher


def test_drive_and_steer_match_mjx(scenes):
    c = scenes["free"]
    mjx_q = drive(c, physics_step, DRIVE)
    c_q = drive(c, CPhysics(c.mj_model), DRIVE)
    r = c.robot_qpos
    turned = np.ptp(mjx_q[:, r[2]])
    assert turned > 1.0  # the sequence turns the car by more than 1 rad
    np.testing.assert_allclose(c_q[:, r], mjx_q[:, r], atol=_FREE_TOLERANCE, rtol=0)

    # C MuJoCo's own implicitfast on the same model parts from MJX.
    yaw = c_implicitfast(c, DRIVE)[:, r[2]]
    assert np.abs(yaw - mjx_q[:, r[2]]).max() > _IMPLICITFAST_YAW_ERROR


def test_steered_push_matches_mjx(scenes):
    c = scenes["push"]
    mjx_q = drive(c, physics_step, PUSH)
    c_q = drive(c, CPhysics(c.mj_model), PUSH)
    box = c.object_qpos[0]
    assert np.linalg.norm(mjx_q[-1, box[:2]] - mjx_q[0, box[:2]]) > 0.1  # the box is pushed
    assert abs(mjx_q[-1, box[2]] - mjx_q[0, box[2]]) > 0.05  # and turned with the car
    xy = [*c.robot_qpos[:2], *box[:2]]
    yaw = [c.robot_qpos[2], box[2]]
    np.testing.assert_allclose(c_q[:, xy], mjx_q[:, xy], atol=_PUSH_TOLERANCE, rtol=0)
    np.testing.assert_allclose(c_q[:, yaw], mjx_q[:, yaw], atol=_PUSH_YAW_TOLERANCE, rtol=0)
    # C MuJoCo's own implicitfast turns the box differently.
    err = np.abs(c_implicitfast(c, PUSH)[:, yaw] - mjx_q[:, yaw]).max()
    assert err > 2 * _PUSH_YAW_TOLERANCE
