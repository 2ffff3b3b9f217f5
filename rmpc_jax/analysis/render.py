"""One closed-loop episode drawn from above, frame by frame, as a GIF (both robot kinds).

:func:`record_episode` runs a planner in the MJX world and keeps every state (and, for
``rmpc``, each step's imagined look-ahead paths); :func:`render_gif` draws them with
matplotlib (workspace, goal, object footprints with the target in red, the robot with the RC
car's bumper and steered wheels, the paths so far) through Pillow, without OpenGL.
``python -m experiments.render_episode`` is the command.
"""

from __future__ import annotations

import math
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

from rmpc_jax.loop import MjxWorld, summarize
from rmpc_jax.planners import make_planner, scene_params

CONFIG = {"rmpc": ("samples", "horizon"), "mpc": ("samples", "horizon"), "open_loop": ("samples",)}


def lookahead_fn(planner, samples: int, horizon: int, disturbance: float = 1.0):
    """Jitted ``(state, obs) -> (paths (K, H, 2), best ())`` of an rmpc step's look-ahead.

    It draws the same K weight vectors from the state's key as ``rmpc``'s step does and
    returns the imagined control-point paths; ``disturbance`` is the planner's reward weight
    (:func:`rmpc_jax.physics.rollout.reward`), so that ``best`` is the planner's choice.
    """
    from rmpc_jax.physics.rollout import DEFAULT_GAMMA, LookaheadConfig, lookahead
    from rmpc_jax.planners.base import controller, lookahead_model, rmp_policy, start_data, task
    from rmpc_jax.planners.search import sample_around

    spec = planner.spec
    config = LookaheadConfig(horizon, spec.lookahead_substeps, DEFAULT_GAMMA,
                             disturbance=disturbance)  # fmt: skip

    def imagine(state, obs):
        _, sub = jax.random.split(state.key)
        weights = sample_around(sub, state.mean, samples)
        p = state.params
        traj = lookahead(config, lookahead_model(spec, p), start_data(p, obs),
                         rmp_policy(spec, p.arrays), controller(spec), weights,
                         task(spec, p.arrays))  # fmt: skip
        point = lambda q: spec.robot.control_point(q, jnp.zeros_like(q))[0]
        return jax.vmap(jax.vmap(point))(traj.robot), jnp.argmax(traj.returns)

    return jax.jit(imagine)


def record_episode(compiled, method: str = "rmpc", steps: int = 80, samples: int = 32,
                   horizon: int = 15, seed: int = 0, lookahead: bool = False, progress: bool = True,
                   search: dict | None = None):  # fmt: skip
    """Run one episode of ``method`` in the MJX world in a host loop, recording every state.

    Args:
      compiled: the scene.
      method: one of :data:`rmpc_jax.planners.METHODS`.
      steps: T, control steps at most (the episode stops at success).
      samples: K (rmpc, mpc, open_loop).
      horizon: H (rmpc, mpc).
      seed: planner PRNG seed.
      lookahead: rmpc: also record each step's K imagined control-point paths.
      progress: show a progress bar.
      search: rmpc: the search settings of :func:`rmpc_jax.planners.make_planner`
        (``{"search": "cem", "iterations": 3}``; default: the paper's single draw), and
        optionally its ``disturbance``.

    Returns:
      ``(log, qs (T' + 1, nq), us (T', 4), looks)``: the :class:`EpisodeLog`, the states and
      actions, and per step ``(paths (K, H, 2), best)`` (empty without ``lookahead``).

    Raises:
      ValueError: ``lookahead`` for another method than rmpc or with ``search="cem"``,
        ``search`` for another method, or ``steps < 1``.
    """
    search = dict(search or {})
    if lookahead and method != "rmpc":
        raise ValueError("--lookahead: only for --method rmpc")
    if lookahead and search.get("search", "sample") != "sample":
        raise ValueError("--lookahead: shows the draws of search='sample' only")
    if search and method != "rmpc":
        raise ValueError(f"search: only for rmpc, got method {method!r}")
    if steps < 1:
        raise ValueError(f"--steps: must be >= 1, got {steps}")
    given = {"samples": samples, "horizon": horizon}
    kw = {k: given[k] for k in CONFIG.get(method, ())}
    if method == "open_loop":
        kw["steps"] = steps
    planner = make_planner(compiled, method, **kw, **search)
    spec = planner.spec
    params = scene_params(compiled)
    step = jax.jit(planner.step)
    disturbance = float(search.get("disturbance", 1.0))
    imagine = lookahead_fn(planner, samples, horizon, disturbance) if lookahead else None
    world = MjxWorld(params, spec.substeps)
    state = planner.init(jax.random.PRNGKey(seed), params)
    obs = world.reset()
    goal = np.asarray(params.arrays.goal)
    tol = float(params.arrays.tolerance)
    oq = spec.oq()
    qs, us, looks = [np.asarray(obs.qpos)], [], []
    for _ in tqdm(range(steps), desc=f"render_episode {method}", disable=not progress):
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


def render_gif(compiled, qs, us, looks, out: pathlib.Path, fps: int, title: str) -> None:
    """Write the GIF: one frame per control step."""
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle, Rectangle

    sc = compiled.scene
    ws = sc.workspace
    rk = compiled.robot
    rq, oq = compiled.robot_qpos, compiled.object_qpos
    point = jax.jit(jax.vmap(lambda q: rk.control_point(q, jnp.zeros_like(q))[0]))
    pts = np.asarray(point(jnp.asarray(qs[:, rq], jnp.float32)))  # (T + 1, 2)
    tgt = qs[:, oq[0, :2]]
    fig = Figure(figsize=(7, 7 * (ws.y[1] - ws.y[0]) / (ws.x[1] - ws.x[0]) + 0.6))
    FigureCanvasAgg(fig)  # no pyplot: no global backend is chosen for the caller
    ax = fig.subplots()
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


def summary_path(out: pathlib.Path) -> pathlib.Path:
    """The JSON summary beside the GIF ``out``: ``<stem>.summary.json``."""
    return out.with_name(out.stem + ".summary.json")



def episode_summary(log, scene: str, method: str, robot: str) -> dict:
    """The JSON summary of a recorded episode (written beside its GIF)."""
    return {
        "scene": scene,
        "method": method,
        "robot": robot,
        "success": bool(log.success),
        "steps": int(log.steps),
        "collision_events": int(log.collision_events),
        "final_distance": float(log.final_distance),
        "nan_count": int(log.nan_count),
    }
