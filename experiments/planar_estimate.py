"""Would a hand-written planar JAX physics path beat MJX on CPU? A throughput estimate.

``python -m experiments.planar_estimate [--samples K] [--horizon H] [--dt DT] [--out FILE]``

Issue 7 allows "an alternative JAX physics path for the planar case" if MJX cannot reach C
MuJoCo's speed. Before building and validating one, this measures the cheapest credible
candidate on the bench's scene: every footprint covered by a few discs, penalty contacts
(spring-damper normal force, regularised Coulomb friction) between the discs of different
bodies, regularised table friction on each body, a velocity servo on the robot, and
semi-implicit Euler, all dense (no scatter), batched over K with ``vmap``. It is a sketch:
not validated against C MuJoCo and not used by the library.

Explicit penalty contacts and regularised friction need a step well below MJX's 0.02 s: the
table friction, regularised over 1 cm/s, is a stiff damper, stable only below 4 ms (checked
by ``--dt``). So the fair unit is **simulated seconds per wall
second** over K rollouts, and this reports it beside MJX's batched ``mjx.step`` (the
bench's ``physics_only`` timing, same scene, same K and H, same process) and C MuJoCo's
``mujoco.rollout``.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib

import jax
import jax.numpy as jnp
import numpy as np

from experiments.bench import DEFAULT_SEED, _timed, c_rollout_steps_per_s, physics_only_fn
from rmpc_jax.rollout import DEFAULT_SUBSTEPS
from rmpc_jax.scene import TIMESTEP, compile_scene, random_scene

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


def main(argv=None) -> dict:
    """Time the planar sketch, MJX and C MuJoCo on the bench scene; print and write JSON."""
    p = argparse.ArgumentParser(prog="python -m experiments.planar_estimate", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--samples", type=int, default=64, help="K")
    p.add_argument("--horizon", type=int, default=20, help="H, control steps of 0.1 s")
    p.add_argument("--dt", type=float, default=0.002, help="planar physics step (s)")
    p.add_argument("--num-objects", type=int, default=6, help="N")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", type=pathlib.Path, default=pathlib.Path("results/planar_estimate.json"))
    args = p.parse_args(argv)
    for name in ("samples", "horizon", "num_objects", "repeats"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')}: must be >= 1")
    # The explicit, regularised table friction is a damper of mu m g / SLIP: stable below
    # dt = 2 SLIP / (mu g) (4 ms); the contact springs allow more (2 / 90 rad/s = 22 ms).
    limit = 2.0 * SLIP / (TABLE_FRICTION * GRAVITY)
    if not 0.0 < args.dt < limit:
        p.error(f"--dt: must be in (0, {limit:.4f}) s, where the explicit table friction is stable")
    K, H, S = args.samples, args.horizon, DEFAULT_SUBSTEPS
    control_dt = S * TIMESTEP
    compiled = compile_scene(random_scene(DEFAULT_SEED, num_objects=args.num_objects))
    sim_s = K * H * control_dt  # simulated seconds per call, all samples

    geom, state0 = make_geometry(compiled)
    run, inner = planar_rollouts_fn(geom, state0, K, H, args.dt, control_dt)
    planar_compile, planar_t = _timed(run, args.repeats)
    mjx_compile, mjx_t = _timed(physics_only_fn(compiled, K, H, S), args.repeats)
    c_steps = c_rollout_steps_per_s(compiled, K, H * S, args.repeats, os.cpu_count() or 1)
    out = {
        "device": jax.devices()[0].device_kind, "cores": os.cpu_count(),
        "jax": jax.__version__, "samples": K, "horizon": H, "num_objects": args.num_objects,
        "planar_dt": args.dt, "planar_steps_per_s": K * H * inner / planar_t,
        "planar_sim_s_per_s": sim_s / planar_t, "planar_compile_s": planar_compile,
        "mjx_dt": TIMESTEP, "mjx_steps_per_s": K * H * S / mjx_t, "mjx_sim_s_per_s": sim_s / mjx_t,
        "mjx_compile_s": mjx_compile, "c_rollout_sim_s_per_s": c_steps * TIMESTEP,
    }  # fmt: skip
    out["ratio_planar_vs_mjx"] = out["planar_sim_s_per_s"] / out["mjx_sim_s_per_s"]
    out["ratio_planar_vs_c_rollout"] = out["planar_sim_s_per_s"] / out["c_rollout_sim_s_per_s"]
    print(json.dumps(out))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    main()
