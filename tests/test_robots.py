"""Robot kinds: the protocol, their MJCF, and the maps from accelerations and commands to actions.

Pure functions on small arrays: nothing here compiles MJX.
"""

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from rmpc_jax.physics.rollout import DEFAULT_SUBSTEPS
from rmpc_jax.robots import (
    CONTACT_HALF_HEIGHT,
    CONTACT_Z,
    ROBOTS,
    Pusher,
    PusherParams,
    RcCar,
    RcCarParams,
    RobotKind,
    get_robot,
)
from rmpc_jax.scene import TIMESTEP

DT = DEFAULT_SUBSTEPS * TIMESTEP  # control period, 0.1 s
P = RcCarParams()
TOL = 1e-5  # float32 norms of values of order 1


def _directions(n=73, scale=1.0):
    ang = jnp.linspace(-math.pi, math.pi, n)
    return scale * jnp.stack([jnp.cos(ang), jnp.sin(ang)], axis=1)  # (n, 2)


def test_every_kind_satisfies_the_protocol_and_is_registered():
    assert set(ROBOTS) == {"pusher", "rccar"}
    for name, kind in ROBOTS.items():
        assert isinstance(kind, RobotKind), name
        assert kind.name == name and get_robot(name) is kind
        p = kind.Params()
        hash(p)  # a static jit argument
        assert kind.radius(p) == pytest.approx(float(np.hypot(*kind.half_extents(p))))
        assert kind.action_to_ctrl(p, jnp.zeros(4)).shape == (kind.nu,)
        np.testing.assert_array_equal(kind.action_to_ctrl(p, jnp.zeros(4)), np.zeros(kind.nu))
    with pytest.raises(ValueError, match="scene.robot.kind: unknown 'tank'; known: pusher, rccar"):
        get_robot("tank")


@pytest.mark.parametrize("kind", [Pusher, RcCar], ids=["pusher", "rccar"])
def test_mjcf_loads_with_the_kinds_joints_actuators_and_contact_slab(kind):
    p = kind.Params()
    xml = (
        "<mujoco><worldbody>" + kind.mjcf_body(p, 0.1, -0.2, 0.3) + "</worldbody><actuator>"
        + kind.mjcf_actuators(p) + "</actuator></mujoco>"
    )  # fmt: skip
    m = mujoco.MjModel.from_xml_string(xml)
    assert (m.nq, m.nu) == (kind.nq, kind.nu)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    for g in kind.collision_geoms():
        gid = m.geom(g).id
        assert d.geom_xpos[gid][2] == pytest.approx(CONTACT_Z)
        assert m.geom_size[gid][2] == pytest.approx(CONTACT_HALF_HEIGHT)
    # qpos is the world pose of the footprint centre (slide joints with ``ref``).
    np.testing.assert_allclose(d.xpos[m.body("robot").id][:2], [0.1, -0.2], atol=1e-9)


def test_pusher_accel_to_action_clips_then_integrates():
    """``a = clip(accel, max_accel)``, ``v = clip(qvel + a dt, max_speed)``, in NumPy."""
    p = PusherParams()

    def np_clip(v, m):
        n = np.linalg.norm(v)
        return v if n <= m else v * m / n

    rng = np.random.default_rng(0)
    fn = jax.jit(lambda qd, acc: Pusher.accel_to_action(p, qd, acc, DT))
    for _ in range(30):
        qd = rng.uniform(-0.3, 0.3, 2)
        acc = rng.normal(0, 3.0, 2)
        u = np.asarray(fn(jnp.asarray(qd, jnp.float32), jnp.asarray(acc, jnp.float32)))
        a = np_clip(acc, p.max_accel)
        np.testing.assert_allclose(u[2:], a, atol=TOL)
        np.testing.assert_allclose(u[:2], np_clip(qd + a * DT, p.max_speed), atol=TOL)
        assert bool(Pusher.within_limits(p, u))
    # A small acceleration passes untouched; the pusher needs no joint positions.
    u = Pusher.accel_to_action(p, jnp.zeros(2), jnp.array([0.5, -0.5]), DT)
    np.testing.assert_allclose(np.asarray(u), [0.05, -0.05, 0.5, -0.5], atol=1e-7)


@pytest.mark.parametrize("kind", [Pusher, RcCar], ids=["pusher", "rccar"])
def test_every_command_and_action_is_brought_within_limits(kind):
    p = kind.Params()
    rng = np.random.default_rng(1)
    scale = np.asarray(kind.command_scale(p))
    q = jnp.array([0.0, 0.0, 0.4])[: kind.nq]
    qd = jnp.array([0.1, 0.05, 0.0])[: kind.nq]
    cmds = jnp.asarray(rng.normal(0, 3, (64, 2)) * scale, jnp.float32)  # mostly beyond limits
    within = jax.vmap(lambda u: kind.within_limits(p, u))
    u = jax.vmap(lambda c: kind.command_to_action(p, q, qd, c, DT))(cmds)
    assert bool(jnp.all(within(u)))
    clipped = kind.clip_command(p, cmds)
    assert np.all(np.abs(np.asarray(clipped)) <= scale * (1 + TOL))
    raw = jnp.asarray(rng.normal(0, 5, (64, 4)), jnp.float32)
    clipped_u = jax.vmap(lambda x: kind.clip_action(p, x))(raw)
    assert bool(jnp.all(within(clipped_u)))
    np.testing.assert_allclose(jax.vmap(lambda x: kind.clip_action(p, x))(clipped_u), clipped_u,
                               atol=TOL)  # fmt: skip  (a projection: clipping twice is clipping once)
    assert not bool(jnp.all(within(raw)))


def test_car_mapping_respects_limits_and_geometry():
    """The RMP-to-command map on its own, for every direction of a desired velocity."""
    q = jnp.array([0.0, 0.0, 0.4])
    qd = jnp.array([0.2 * math.cos(0.4), 0.2 * math.sin(0.4), 0.0])
    u = jax.vmap(lambda a: RcCar.accel_to_action(P, qd, a, DT, qpos_r=q))(_directions(scale=3.0))
    assert bool(jnp.all(jax.vmap(lambda x: RcCar.within_limits(P, x))(u)))
    assert float(jnp.max(jnp.abs(u[:, 1]))) == pytest.approx(P.max_steer)
    # Every action obeys the bicycle: omega = v tan(delta) / L.
    np.testing.assert_allclose(u[:, 3], u[:, 0] * jnp.tan(u[:, 1]) / P.wheelbase, atol=TOL)
    # A desired velocity inside the reachable cone is realised exactly (no clipping):
    # the footprint centre then moves at v (h + b tan(delta) / L n).
    w = jnp.array([0.2, 0.02])
    v, delta = RcCar.point_to_command(P, 0.0, w)
    np.testing.assert_allclose(
        [v, v * P.reach * math.tan(float(delta)) / P.wheelbase], w, atol=1e-6
    )
    # Straight behind: reverse; to the left: turn left at full lock, forward.
    assert float(RcCar.point_to_command(P, 0.0, jnp.array([-0.2, 0.0]))[0]) < 0
    v, delta = RcCar.point_to_command(P, 0.0, jnp.array([0.0, 0.2]))
    assert float(v) > 0 and float(delta) == pytest.approx(P.max_steer)
    assert not bool(RcCar.within_limits(P, jnp.array([0.1, P.max_steer * 1.01, 0.0, 0.0])))
    assert bool(Pusher.within_limits(Pusher.Params(), jnp.array([0.2, 0.2, 1.0, 1.0])))
    with pytest.raises(ValueError, match="qpos_r is required"):
        RcCar.accel_to_action(P, qd, jnp.zeros(2), DT)


def test_turning_and_heading():
    assert Pusher.turning(PusherParams()) is None
    radius, axle = RcCar.turning(P)
    assert radius == pytest.approx(P.wheelbase / math.tan(P.max_steer)) and axle == P.reach
    assert float(Pusher.heading(jnp.array([1.0, 2.0]), jnp.float32(0.3))) == pytest.approx(0.3)
    assert float(RcCar.heading(jnp.array([1.0, 2.0, -0.7]), jnp.float32(0.3))) == pytest.approx(-0.7)


def test_car_mapping_drives_in_the_given_gear():
    """``gear`` overrides the reverse_angle rule; against a moving car it brakes first.

    -1 reverses toward a sideways ``w``, +1 drives forward toward one behind, 0 is the rule.
    """
    sideways = jnp.array([0.02, 0.2])  # 84 deg off the heading: the rule drives forward
    behind = jnp.array([-0.2, 0.03])  # 171 deg: the rule reverses
    for w in (sideways, behind):
        rule = RcCar.point_to_command(P, 0.0, w)
        np.testing.assert_array_equal(RcCar.point_to_command(P, 0.0, w, jnp.float32(0.0)), rule)
    assert float(RcCar.point_to_command(P, 0.0, sideways)[0]) > 0
    v, delta = RcCar.point_to_command(P, 0.0, sideways, jnp.float32(-1.0))
    # Reversing with the wheels turned right swings the centre left, toward w.
    assert float(v) < 0 and float(delta) == pytest.approx(-P.max_steer)
    assert float(RcCar.point_to_command(P, 0.0, behind)[0]) < 0
    assert float(RcCar.point_to_command(P, 0.0, behind, jnp.float32(1.0))[0]) > 0
    # Moving forward at 0.2 m/s with the plan in reverse: the action brakes at max_accel.
    q, qd = jnp.zeros(3), jnp.array([0.2, 0.0, 0.0])
    u = RcCar.accel_to_action(P, qd, jnp.array([0.0, 1.0]), DT, qpos_r=q, gear=jnp.float32(-1.0))
    assert float(u[2]) == pytest.approx(-P.max_accel) and bool(RcCar.within_limits(P, u))
    # The pusher accepts and ignores a gear.
    p = PusherParams()
    np.testing.assert_array_equal(
        Pusher.accel_to_action(p, jnp.zeros(2), jnp.ones(2), DT, gear=jnp.float32(-1.0)),
        Pusher.accel_to_action(p, jnp.zeros(2), jnp.ones(2), DT),
    )


def test_approach_speed_of_each_kind():
    assert Pusher.approach_speed(PusherParams()) is None
    assert RcCar.approach_speed(P) == P.approach_speed <= P.max_speed
