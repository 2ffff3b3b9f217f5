"""A hand-written planar JAX physics sketch: disc-covered bodies with penalty contacts.

Every footprint is covered by a few discs (:func:`disc_cover`); discs of different bodies
touch through spring-damper normal forces with regularised Coulomb friction, each body
slides on the table with regularised friction, the robot follows a velocity servo, and
:func:`planar_step` integrates with semi-implicit Euler, all dense (no scatter) and batched
over K with ``vmap`` (:func:`planar_rollouts_fn`). It is a throughput sketch for
``python -m experiments.planar_estimate``: not validated against C MuJoCo and not used by
the planners.

Shapes: B bodies (robot first), D discs per body, K samples, H control steps.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

GRAVITY = 9.81
CONTACT_STIFFNESS = 3000.0  # N/m
CONTACT_DAMPING = 20.0  # N s/m
CONTACT_FRICTION = 0.5
TABLE_FRICTION = 0.5
SERVO_GAIN = 75.0  # N s/m, the pusher's velocity actuator
SLIP = 0.01  # m/s: regularisation of both Coulomb laws


def disc_cover(half: np.ndarray, radius: float, discs: int) -> tuple[np.ndarray, np.ndarray]:
    """Up to ``discs`` discs (offsets (D, 2), radii (D,)) covering a rounded box footprint.

    A box ``(hx, hy)`` is covered along its long axis by discs of its short half extent,
    a disc (``half`` 0) by itself; unused slots get radius 0 (they never touch).
    """
    hx, hy = float(half[0]), float(half[1])
    if max(hx, hy) < 1e-9:
        off, rad = np.zeros((1, 2)), np.array([radius])
    else:
        long_x = hx >= hy
        a, b = (hx, hy) if long_x else (hy, hx)
        n = min(discs, int(np.ceil(a / max(b, 1e-3))))
        t = np.linspace(-(a - b), a - b, n) if n > 1 else np.zeros(1)
        off = np.stack([t, np.zeros(n)], 1) if long_x else np.stack([np.zeros(n), t], 1)
        rad = np.full(n, b * np.sqrt(2.0) + radius)  # the disc reaches the box's corners
    pad = discs - len(rad)
    return np.pad(off, ((0, pad), (0, 0))), np.pad(rad, (0, pad))


def planar_step(geom: dict, state: tuple, u: jax.Array, dt: float, table: float = TABLE_FRICTION):
    """One semi-implicit Euler step of B bodies; ``state = (pos (B,2), yaw (B,), vel (B,2), omega (B,))``."""
    p, th, v, w = state
    off, rad, mass, inertia, other = (
        geom["off"],
        geom["rad"],
        geom["mass"],
        geom["inertia"],
        geom["other"],
    )
    nb, nd = rad.shape
    c, s = jnp.cos(th), jnp.sin(th)
    rot = jnp.stack([jnp.stack([c, -s], -1), jnp.stack([s, c], -1)], -2)  # (B, 2, 2)
    r = jnp.einsum("bij,bdj->bdi", rot, off).reshape(nb * nd, 2)  # disc offsets, world frame
    x = jnp.repeat(p, nd, 0) + r
    vd = jnp.repeat(v, nd, 0) + jnp.repeat(w, nd)[:, None] * jnp.stack([-r[:, 1], r[:, 0]], -1)
    d = x[None, :] - x[:, None]  # (BD, BD, 2): from disc i to disc j
    dist = jnp.sqrt(jnp.sum(d * d, -1) + 1e-12)
    n = d / dist[..., None]
    reach = rad.reshape(-1)[:, None] + rad.reshape(-1)[None, :]
    pen = jnp.maximum(reach - dist, 0.0) * other * (reach > 0)
    vr = vd[None, :] - vd[:, None]
    vn = jnp.sum(vr * n, -1)
    fn = jnp.maximum(CONTACT_STIFFNESS * pen - CONTACT_DAMPING * vn * (pen > 0), 0.0)
    vt = vr - vn[..., None] * n
    ft = (
        -CONTACT_FRICTION
        * fn[..., None]
        * vt
        / (jnp.linalg.norm(vt, axis=-1, keepdims=True) + SLIP)
    )
    f = (fn[..., None] * n + ft).sum(0)  # (BD, 2) force on each disc from all the others
    force = f.reshape(nb, nd, 2).sum(1)
    torque = (r[:, 0] * f[:, 1] - r[:, 1] * f[:, 0]).reshape(nb, nd).sum(1)
    speed = jnp.linalg.norm(v, axis=-1, keepdims=True)
    force = force - table * mass[:, None] * GRAVITY * v / (speed + SLIP)
    torque = torque - table * mass * GRAVITY * geom["arm"] * w / (jnp.abs(w) + SLIP)
    force = force.at[0].add(SERVO_GAIN * (u - v[0]))
    v = v + dt * force / mass[:, None]
    w = w + dt * torque / inertia
    return p + dt * v, th + dt * w, v, w


def disc_geometry(halves, radii, mass, discs: int = 4) -> dict:
    """The :func:`planar_step` geometry of B bodies.

    Footprint half extents (B of (2,)), corner radii (B,) and masses (B,); the inertia and the
    table-friction arm come from each footprint's bounding radius.
    """
    cover = [disc_cover(np.asarray(h), r, discs) for h, r in zip(halves, radii)]
    mass = np.asarray(mass, np.float32)
    size = np.array([np.hypot(*h) + r for h, r in zip(halves, radii)], np.float32)
    body = np.repeat(np.arange(len(cover)), discs)
    return {
        "off": jnp.asarray(np.stack([c[0] for c in cover]), jnp.float32),
        "rad": jnp.asarray(np.stack([c[1] for c in cover]), jnp.float32),
        "mass": jnp.asarray(mass),
        "inertia": jnp.asarray(mass * size**2 / 3.0),
        "arm": jnp.asarray(size / 2.0),
        "other": jnp.asarray(body[:, None] != body[None, :], jnp.float32),
    }


def make_geometry(compiled, discs: int = 4) -> tuple[dict, tuple]:
    """Disc covers, masses and the initial state of a compiled pusher scene."""
    a = compiled.arrays
    halves = [np.asarray(a.robot_half)] + [np.asarray(sh[:2]) for sh in a.shapes]
    radii = [0.0] + [float(sh[2]) for sh in a.shapes]
    m = compiled.mj_model
    geom = disc_geometry(halves, radii, [m.body_mass[b] for b in range(1, m.nbody)], discs)
    nb = len(halves)
    q = compiled.qpos0()
    poses = np.stack([np.r_[q[compiled.robot_qpos[:2]], 0.0]]
                     + [q[list(row)] for row in compiled.object_qpos])  # fmt: skip
    state = (jnp.asarray(poses[:, :2], jnp.float32), jnp.asarray(poses[:, 2], jnp.float32),
             jnp.zeros((nb, 2), jnp.float32), jnp.zeros(nb, jnp.float32))  # fmt: skip
    return geom, state


def planar_rollouts_fn(geom: dict, state0: tuple, samples: int, horizon: int, dt: float,
                       control_dt: float):  # fmt: skip
    """Jitted K rollouts of H control steps of ``control_dt`` each, ``dt`` physics steps."""
    inner = int(round(control_dt / dt))

    @jax.jit
    def f(us):  # (K, H, 2)
        def one(u_seq):
            def control(s, u):
                s = jax.lax.fori_loop(0, inner, lambda _, s: planar_step(geom, s, u, dt), s)
                return s, s[0]

            return jax.lax.scan(control, state0, u_seq)[1]

        return jax.vmap(one)(us)

    us = jnp.asarray(np.random.default_rng(0).normal(0.0, 0.15, (samples, horizon, 2)), jnp.float32)
    return (lambda: f(us)), inner
