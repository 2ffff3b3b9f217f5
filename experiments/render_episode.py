"""Render one closed-loop episode from above as a GIF: ``python -m experiments.render_episode``.

Example::

    python -m experiments.render_episode --scene scene.json --method rmpc --out episode.gif

The planner drives the MJX planning model of the scene (``--scene``: a version-1 scene JSON;
either robot kind) for up to ``--steps`` control steps, stopping at success. Each frame is a
matplotlib top-down drawing: workspace, goal disc, object footprints (target red), the
robot (the RC car with its bumper and steered front wheels), and the paths of the target
and of the robot's control point so far. With ``--lookahead`` (``rmpc`` only) it overlays
the K imagined control-point paths of that step's look-ahead (the paper's look-ahead motion
field), the winning one in green. No OpenGL is needed: frames go through matplotlib's
Pillow writer. Beside the GIF it writes ``<out stem>.summary.json`` with the episode's statistics.
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

from rmpc_jax.episode import MjxWorld, summarize
from rmpc_jax.planners import METHODS, make_planner, scene_params
from rmpc_jax.scene import Scene, compile_scene

CONFIG = {"rmpc": ("samples", "horizon"), "mpc": ("samples", "horizon"), "open_loop": ("samples",)}


def parse_args(argv=None) -> argparse.Namespace:
    """Command-line arguments."""
    p = argparse.ArgumentParser(
        prog="python -m experiments.render_episode",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--scene", type=pathlib.Path, required=True, help="version-1 scene JSON file")
    p.add_argument("--method", default="rmpc", choices=METHODS)
    p.add_argument(
        "--out",
        type=pathlib.Path,
        default=pathlib.Path("episode.gif"),
        help="output GIF (a .summary.json is written beside it)",
    )
    p.add_argument("--steps", type=int, default=80, help="T, control steps (0.1 s each)")
    p.add_argument("--samples", type=int, default=32, help="K (rmpc, mpc, open_loop)")
    p.add_argument("--horizon", type=int, default=15, help="H (rmpc, mpc)")
    p.add_argument("--seed", type=int, default=0, help="planner PRNG seed")
    p.add_argument("--fps", type=int, default=10, help="frames per second (10 = real time)")
    p.add_argument(
        "--lookahead",
        action="store_true",
        help="rmpc: overlay the K look-ahead rollouts of every step",
    )
    args = p.parse_args(argv)
    if args.lookahead and args.method != "rmpc":
        p.error("--lookahead: only for --method rmpc")
    if args.steps < 1:
        p.error(f"--steps: must be >= 1, got {args.steps}")
    return args


def lookahead_fn(planner, samples: int, horizon: int):
    """Jitted ``(state, obs) -> (paths (K, H, 2), best ())`` of an rmpc step's look-ahead.

    It draws the same K weight vectors from the state's key as ``rmpc``'s step does and
    returns the imagined control-point paths.
    """
    from rmpc_jax.planners.base import controller, rmp_policy, start_data, task
    from rmpc_jax.planners.rmpc import sample_around
    from rmpc_jax.rollout import DEFAULT_GAMMA, lookahead

    spec = planner.spec

    def imagine(state, obs):
        _, sub = jax.random.split(state.key)
        weights = sample_around(sub, state.mean, samples)
        p = state.params
        traj = lookahead(
            p.model, start_data(p, obs), rmp_policy(spec, p.arrays), controller(spec), weights,
            task(spec, p.arrays), horizon, spec.substeps, DEFAULT_GAMMA,
        )  # fmt: skip
        point = lambda q: spec.robot.control_point(q, jnp.zeros_like(q))[0]
        return jax.vmap(jax.vmap(point))(traj.robot), jnp.argmax(traj.returns)

    return jax.jit(imagine)


def run(compiled, args):
    """Run the episode in a host loop; returns (EpisodeLog, qvel-free frames, look-aheads)."""
    kw = {k: getattr(args, k) for k in CONFIG.get(args.method, ())}
    if args.method == "open_loop":
        kw["steps"] = args.steps
    planner = make_planner(compiled, args.method, **kw)
    spec = planner.spec
    params = scene_params(compiled)
    step = jax.jit(planner.step)
    imagine = lookahead_fn(planner, args.samples, args.horizon) if args.lookahead else None
    world = MjxWorld(params, spec.substeps)
    state = planner.init(jax.random.PRNGKey(args.seed), params)
    obs = world.reset()
    goal = np.asarray(params.arrays.goal)
    tol = float(params.arrays.tolerance)
    oq = spec.oq()
    qs, us, looks = [np.asarray(obs.qpos)], [], []
    for _ in tqdm(range(args.steps), desc=f"render_episode {args.method}"):
        if imagine is not None:
            paths, best = imagine(state, obs)
            looks.append((np.asarray(paths), int(best)))
        u, state = step(state, obs)
        obs = world.step(spec.robot.action_to_ctrl(spec.robot_params, u))
        qs.append(np.asarray(obs.qpos))
        us.append(np.asarray(u))
        if np.linalg.norm(qs[-1][oq[0, :2]] - goal) <= tol:
            break
    nan = getattr(state, "nan_count", 0)
    log = summarize(jnp.asarray(np.array(qs)), jnp.asarray(np.array(us)), jnp.asarray(goal), tol,
                    oq, nan)  # fmt: skip
    return log, np.array(qs), np.array(us), looks


def _box(ax, x, y, yaw, hx, hy, dx=0.0, **kw):
    """A rectangle of half extents (hx, hy) centred ``dx`` ahead of (x, y) along ``yaw``."""
    from matplotlib.patches import Polygon

    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([[dx + hx, hy], [dx - hx, hy], [dx - hx, -hy], [dx + hx, -hy]])
    pts = local @ np.array([[c, s], [-s, c]]) + np.array([x, y])
    return ax.add_patch(Polygon(pts, closed=True, **kw))


def draw_robot(ax, compiled, q_r, u):
    """Patches of the robot at joint state ``q_r`` (nr,) with action ``u`` (4,)."""
    rk, p = compiled.robot, compiled.robot_params
    x, y = float(q_r[0]), float(q_r[1])
    yaw = float(q_r[2]) if rk.nq >= 3 else compiled.scene.robot.yaw
    hx, hy = rk.half_extents(p)
    if rk.name != "rccar":
        return [_box(ax, x, y, yaw, hx, hy, fc="tab:blue", ec="k", zorder=4)]
    out = []
    lc = p.length - p.bumper_depth
    out.append(
        _box(
            ax,
            x,
            y,
            yaw,
            lc / 2,
            p.width / 2,
            dx=-p.bumper_depth / 2,
            fc="tab:blue",
            ec="k",
            alpha=0.8,
            zorder=4,
        )
    )
    out.append(
        _box(
            ax,
            x,
            y,
            yaw,
            p.bumper_depth / 2,
            p.bumper_width / 2,
            dx=p.bumper_x,
            fc="k",
            ec="k",
            zorder=5,
        )
    )
    c, s = math.cos(yaw), math.sin(yaw)
    delta = float(u[1]) if u is not None else 0.0
    for ax_x, steer in ((p.rear_axle, 0.0), (p.rear_axle + p.wheelbase, delta)):
        for side in (-1, 1):
            wx = x + c * ax_x - s * side * 0.4 * p.width
            wy = y + s * ax_x + c * side * 0.4 * p.width
            out.append(_box(ax, wx, wy, yaw + steer, 0.03, 0.012, fc="0.15", ec="0.15", zorder=5))
    return out


def draw_objects(ax, compiled, q):
    """Footprint patches of every object at qpos ``q`` (nq,), compiled order (target first)."""
    from matplotlib.patches import Circle

    out = []
    for k, i in enumerate(compiled.order):
        fp = compiled.scene.objects[i].footprint
        x, y, yaw = (float(v) for v in q[compiled.object_qpos[k]])
        color = "tab:red" if k == 0 else "0.6"
        if fp.kind == "box":
            out.append(_box(ax, x, y, yaw, fp.half[0], fp.half[1], fc=color, ec="k", zorder=3))
        else:
            out.append(ax.add_patch(Circle((x, y), fp.half[0], fc=color, ec="k", zorder=3)))
    return out


def render(compiled, qs, us, looks, out: pathlib.Path, fps: int, title: str) -> None:
    """Write the GIF: one frame per control step."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.patches import Circle, Rectangle

    sc = compiled.scene
    ws = sc.workspace
    rk = compiled.robot
    rq, oq = compiled.robot_qpos, compiled.object_qpos
    point = jax.jit(jax.vmap(lambda q: rk.control_point(q, jnp.zeros_like(q))[0]))
    pts = np.asarray(point(jnp.asarray(qs[:, rq], jnp.float32)))  # (T + 1, 2)
    tgt = qs[:, oq[0, :2]]
    fig, ax = plt.subplots(figsize=(7, 7 * (ws.y[1] - ws.y[0]) / (ws.x[1] - ws.x[0]) + 0.6))
    ax.add_patch(
        Rectangle(
            (ws.x[0], ws.y[0]), ws.x[1] - ws.x[0], ws.y[1] - ws.y[0], fc="0.93", ec="0.5", zorder=0
        )
    )
    ax.add_patch(
        Circle((sc.goal.x, sc.goal.y), sc.goal.tolerance, fc="tab:green", alpha=0.35, zorder=1)
    )
    ax.set(xlim=ws.x, ylim=ws.y, aspect="equal", xlabel="x (m)", ylabel="y (m)")
    dynamic: list = []  # artists of the current frame

    def frame(t):
        for a in dynamic:
            a.remove()
        dynamic.clear()
        if looks and t < len(looks):
            paths, best = looks[t]
            for k, path in enumerate(paths):
                if k != best:
                    dynamic.extend(
                        ax.plot(path[:, 0], path[:, 1], color="0.3", lw=0.7, alpha=0.6, zorder=6)
                    )
            dynamic.extend(
                ax.plot(paths[best, :, 0], paths[best, :, 1], color="tab:green", lw=1.8, zorder=7)
            )
        dynamic.extend(ax.plot(tgt[: t + 1, 0], tgt[: t + 1, 1], color="tab:red", lw=1, zorder=2))
        dynamic.extend(ax.plot(pts[: t + 1, 0], pts[: t + 1, 1], color="tab:blue", lw=1, zorder=2))
        dynamic.extend(draw_objects(ax, compiled, qs[t]))
        dynamic.extend(draw_robot(ax, compiled, qs[t, rq], us[min(t, len(us) - 1)]))
        ax.set_title(f"{title}   t = {t * 0.1:.1f} s")
        return dynamic

    anim = FuncAnimation(fig, frame, frames=len(qs), blit=False)
    anim.save(out, writer=PillowWriter(fps=fps))
    plt.close(fig)


def summary_path(out: pathlib.Path) -> pathlib.Path:
    """The JSON summary beside the GIF ``out``: ``<stem>.summary.json``."""
    return out.with_name(out.stem + ".summary.json")


def main(argv=None) -> None:
    """Run the episode, write the GIF and the JSON summary."""
    args = parse_args(argv)
    if summary_path(args.out).resolve() == args.scene.resolve():
        raise SystemExit(f"--out: its summary {summary_path(args.out)} would overwrite --scene")
    compiled = compile_scene(Scene.from_json(args.scene.read_text()))
    log, qs, us, looks = run(compiled, args)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    title = f"{args.method} / {compiled.scene.robot.kind}"
    render(compiled, qs, us, looks, args.out, args.fps, title)
    summary = {
        "scene": str(args.scene),
        "method": args.method,
        "robot": compiled.scene.robot.kind,
        "success": bool(log.success),
        "steps": int(log.steps),
        "collision_events": int(log.collision_events),
        "final_distance": float(log.final_distance),
        "nan_count": int(log.nan_count),
    }
    summary_path(args.out).write_text(json.dumps(summary, indent=2))
    print(f"wrote {args.out}: {json.dumps(summary)}")


if __name__ == "__main__":
    main()
