"""Plot the RMPflow pushing field for a sample scene: ``python -m experiments.motion_field``.

Left panel: the paper's pushing field alone, in the target frame (streamlines), showing the
push position behind the target and the runaway region in front of it. Right panel: the
full :func:`rmpc_jax.rmp.rmp_accel` acceleration at rest over the plane, the footprints (solid)
and the robot-centre keep-out lines (dashed), and trajectories of a double integrator with
the pusher's limits driven by the field, the target held fixed (they end pressing on it at
the push position). Writes ``motion_field.png`` and ``motion_field.json`` into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import pathlib
from typing import TYPE_CHECKING

# NumPy, JAX and the field are imported where they are used, so that --help answers without them.
if TYPE_CHECKING:
    import jax

    from rmpc_jax import rmp

ROBOT_RADIUS = 0.104  # the 0.06 x 0.20 m bumper's bounding radius
DT = 0.02  # s


def sample_scene() -> rmp.SceneState:
    """A box target, a goal 0.7 m away and three obstacles (two cans and a box)."""
    import jax.numpy as jnp

    from rmpc_jax import rmp

    return rmp.SceneState(
        target_pose=jnp.array([0.0, 0.0, 0.2]),
        target_shape=jnp.array([0.05, 0.04, 0.0]),
        obstacle_pose=jnp.array([[0.38, 0.30, 0.0], [0.30, -0.28, 0.6], [-0.35, 0.30, 0.0]]),
        obstacle_shape=jnp.array([[0.0, 0.0, 0.05], [0.06, 0.03, 0.0], [0.0, 0.0, 0.04]]),
        goal=jnp.array([0.70, 0.22]),
    )


def _project_out(p, v, pose, shape, radius):
    """Non-penetration: push ``p`` out of one footprint and drop the inward velocity."""
    import jax
    import jax.numpy as jnp

    from rmpc_jax import rmp

    d, g = jax.value_and_grad(rmp.footprint_sdf)(p, pose, shape)
    n = g / jnp.maximum(jnp.linalg.norm(g), 1e-6)
    pen = radius - d
    vn = jnp.dot(v, n)
    hit = pen > 0.0
    return jnp.where(hit, p + pen * n, p), jnp.where(hit & (vn < 0.0), v - vn * n, v)


def rollout(p0: jax.Array, scene: rmp.SceneState, weights: jax.Array, steps: int):
    """Integrate the field from rest at ``p0`` (2,), clipping like the pusher's robot layer.

    Returns:
      positions (steps, 2), clearance to the target (steps,), to the obstacles (steps,).
    """
    import jax
    import jax.numpy as jnp

    from rmpc_jax import rmp
    from rmpc_jax.vec import clip_norm

    def step(carry, _):
        p, v = carry
        a = rmp.rmp_accel(rmp.RobotState(p, v, jnp.float32(ROBOT_RADIUS)), scene, weights)
        v = clip_norm(v + DT * clip_norm(a, rmp.tuning.MAX_ACCEL), rmp.tuning.MAX_SPEED)
        p, v = _project_out(p + DT * v, v, scene.target_pose, scene.target_shape, ROBOT_RADIUS)
        sdf = jax.vmap(rmp.footprint_sdf, (None, 0, 0))
        obs = jnp.min(sdf(p, scene.obstacle_pose, scene.obstacle_shape)) - ROBOT_RADIUS
        tgt = rmp.footprint_sdf(p, scene.target_pose, scene.target_shape) - ROBOT_RADIUS
        return (p, v), (p, tgt, obs)

    _, out = jax.lax.scan(step, (p0, jnp.zeros(2)), None, length=steps)
    return out


def _footprint_contours(ax, X, Y, pose, shape, color, label=None):
    import jax
    import jax.numpy as jnp
    import numpy as np

    from rmpc_jax import rmp

    sdf = jax.vmap(rmp.footprint_sdf, (0, None, None))
    pts = jnp.stack([X.ravel(), Y.ravel()], axis=1)
    D = np.asarray(sdf(pts, pose, shape)).reshape(X.shape)
    ax.contourf(X, Y, D, levels=[-1e3, 0.0], colors=[color], alpha=0.8)
    ax.contour(X, Y, D, levels=[ROBOT_RADIUS], colors=[color], linestyles="dashed", linewidths=1)


def main(argv=None) -> None:
    """Compute the field and trajectories and write the figure and a JSON summary."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out",
        type=pathlib.Path,
        default=pathlib.Path("results/motion_field"),
        help="output folder",
    )
    parser.add_argument("--grid", type=int, default=29, help="quiver arrows per axis")
    parser.add_argument("--steps", type=int, default=750, help="trajectory length (x 0.02 s)")
    args = parser.parse_args(argv)
    import jax
    import jax.numpy as jnp
    import numpy as np
    from tqdm import tqdm

    from rmpc_jax import rmp

    args.out.mkdir(parents=True, exist_ok=True)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scene = sample_scene()
    weights = rmp.default_weights()
    c = np.asarray(scene.target_pose[:2])
    u = np.asarray(rmp.push_frame(scene))
    R = np.stack([u, [-u[1], u[0]]], axis=1)  # target frame -> world
    starts_local = np.array([[0.45, 0.0], [0.3, 0.3], [0.0, -0.4], [-0.45, 0.15], [0.6, -0.15]])
    starts = c[None, :] + starts_local @ R.T

    pbar = tqdm(total=3 + len(starts), desc="motion_field")
    lo, hi = np.array([-0.7, -0.6]), np.array([1.0, 0.7])
    gx, gy = np.linspace(lo[0], hi[0], args.grid), np.linspace(lo[1], hi[1], args.grid)
    QX, QY = np.meshgrid(gx, gy)
    pts = jnp.asarray(np.stack([QX.ravel(), QY.ravel()], axis=1), jnp.float32)
    at_rest = jax.jit(
        jax.vmap(
            lambda p: rmp.rmp_accel(
                rmp.RobotState(p, jnp.zeros(2), jnp.float32(ROBOT_RADIUS)), scene, weights
            )
        )
    )
    acc = np.asarray(at_rest(pts))
    pbar.update()

    run = jax.jit(lambda p0: rollout(p0, scene, weights, args.steps))
    trajs, summary = [], []
    for s in starts:
        P, tgt, obs = (np.asarray(x) for x in run(jnp.asarray(s, jnp.float32)))
        trajs.append(P)
        loc = (P[-1] - c) @ R
        summary.append(
            {
                "start": s.round(4).tolist(),
                "final": P[-1].round(4).tolist(),
                "final_target_frame": loc.round(4).tolist(),
                "min_obstacle_clearance": float(obs.min()),
                "min_target_clearance": float(tgt.min()),
            }
        )
        pbar.update()

    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(15, 6.5), width_ratios=(1, 1.35))
    # Left: the paper's field in the target frame, in units of h = m / 2.
    s = np.linspace(-6.0, 6.0, 121)
    SX, SY = np.meshgrid(s, s)
    a = np.ones(4)
    V = jax.vmap(lambda q: rmp.push_field(q, 1.0, a))(
        jnp.asarray(np.stack([SX, SY], -1).reshape(-1, 2))
    )
    V = np.asarray(V).reshape(SX.shape + (2,))
    speed = np.linalg.norm(V, axis=-1)
    ax0.streamplot(SX, SY, V[..., 0], V[..., 1], color=np.log1p(speed), cmap="viridis", density=1.4)
    ax0.add_patch(plt.Circle((0, 0), 1.0, color="tab:red", alpha=0.5))
    ax0.plot([-1, 1], [0, 0], "o", color="k")
    ax0.annotate("push position (-h, 0)", (-1, 0), (-5.5, -1.5), arrowprops={"arrowstyle": "->"})
    ax0.annotate(
        "unstable (h, 0):\nruns away in front", (1, 0), (2.0, 2.5), arrowprops={"arrowstyle": "->"}
    )
    ax0.annotate("goal direction", (5.5, -5.3), (2.5, -5.4), arrowprops={"arrowstyle": "->"})
    ax0.set(
        xlim=(-6, 6),
        ylim=(-6, 6),
        aspect="equal",
        xlabel="x / h",
        ylabel="y / h",
        title="paper's pushing field (a1..a4 = 1), target frame",
    )
    pbar.update()

    # Right: the combined field in the world.
    mag = np.linalg.norm(acc, axis=1)
    dirs = acc / np.maximum(mag, 1e-9)[:, None]
    q = ax1.quiver(
        QX,
        QY,
        dirs[:, 0].reshape(QX.shape),
        dirs[:, 1].reshape(QX.shape),
        mag.reshape(QX.shape),
        cmap="viridis",
        scale=38,
        width=0.003,
        headwidth=4,
        headlength=4.5,
    )
    fig.colorbar(q, ax=ax1, label="|a| at rest (m/s²), arrows normalised")
    fx, fy = np.linspace(lo[0], hi[0], 400), np.linspace(lo[1], hi[1], 320)
    FX, FY = np.meshgrid(fx, fy)
    _footprint_contours(ax1, FX, FY, scene.target_pose, scene.target_shape, "tab:red")
    for pose, shape in zip(scene.obstacle_pose, scene.obstacle_shape, strict=True):
        _footprint_contours(ax1, FX, FY, pose, shape, "dimgray")
    for P in trajs:
        ax1.plot(P[:, 0], P[:, 1], lw=2)
        ax1.plot(P[0, 0], P[0, 1], "o", color="k", ms=5)
        ax1.plot(P[-1, 0], P[-1, 1], "x", color="k", ms=8)
    g = np.asarray(scene.goal)
    ax1.plot(g[0], g[1], "*", color="tab:green", ms=18, label="goal")
    ax1.arrow(c[0], c[1], 0.15 * u[0], 0.15 * u[1], width=0.004, color="tab:green")
    # In front of the target the orbit leaf picks a side: a split line, not a trap.
    split = c[None, :] + np.array([[0.2], [2.0]]) * u[None, :]
    ax1.plot(split[:, 0], split[:, 1], ":", color="k", lw=1, label="orbit split line")
    hx, hy, hr = (float(x) for x in scene.target_shape)
    p_pre = c - u * (min(hx, hy) + hr + ROBOT_RADIUS)
    ax1.plot(*p_pre, "s", mfc="none", color="k", ms=9, label="pre-push point (attractor)")
    ax1.set(
        xlim=(lo[0], hi[0]),
        ylim=(lo[1], hi[1]),
        aspect="equal",
        xlabel="x (m)",
        ylabel="y (m)",
        title="rmp_accel at rest (default weights), target fixed",
    )
    ax1.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out / "motion_field.png", dpi=110)
    plt.close(fig)
    (args.out / "motion_field.json").write_text(json.dumps({"trajectories": summary}, indent=2))
    pbar.update()
    pbar.close()
    print(f"wrote {args.out / 'motion_field.png'}")


if __name__ == "__main__":
    main()
