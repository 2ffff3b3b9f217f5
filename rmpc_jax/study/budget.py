"""The episode budget T: success against T from one study, and a per-scene default budget.

A closed-loop episode does not depend on its budget until the budget ends it: the planner
sees only the current state and its own key, and success ends a trajectory (``steps`` is
the first success step + 1). So a study run once at a long T gives every method's success
at any shorter T': an episode succeeds within T' exactly when it succeeded at step
``steps <= T'``. The one exception is ``open_loop``, which optimises one command sequence
over the whole episode: its curve is the success of a T-step plan cut at T', not of a
T'-step plan.

:func:`auto_steps` is the default budget of ``sim_eval --steps auto``: the robot's path
(robot to target, then target to goal) driven at ``BUDGET_SPEED_FRACTION`` of the robot's
speed limit, with :data:`BUDGET_MARGIN` and at least :data:`BUDGET_FLOOR` steps, so that a
larger table or a robot that starts far away is not cut short.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np

from rmpc_jax.rollout import DEFAULT_SUBSTEPS
from rmpc_jax.scene.arrays import TIMESTEP

CONTROL_DT = DEFAULT_SUBSTEPS * TIMESTEP  # s per control step
BUDGET_SPEED_FRACTION = 0.5  # of the robot's max_speed: the mean speed of an episode's path
BUDGET_MARGIN = 2.0  # factor on the path time: detours, turns and the slow final push
BUDGET_FLOOR = 80  # control steps: the study's fixed budget, the least auto gives


def success_by_steps(rows: Iterable[dict], grid: Sequence[int]) -> dict[str, list[float]]:
    """Success fraction of each method within each budget of ``grid`` (control steps).

    Args:
      rows: ``episodes.jsonl`` rows (``method``, ``success``, ``steps``).
      grid: budgets T' in increasing order, each at most the study's T.

    Returns:
      ``{method: [fraction succeeded within T' for T' in grid]}``.
    """
    by_method: dict[str, list[int]] = {}
    for r in rows:
        by_method.setdefault(r["method"], []).append(int(r["steps"]) if r["success"] else -1)
    out = {}
    for method, steps in by_method.items():
        s = np.asarray(steps)
        ok = s > 0
        out[method] = [float(np.mean(ok & (s <= t))) for t in grid]
    return out


def saturation_steps(curves: dict[str, list[float]], grid: Sequence[int],
                     tolerance: float) -> int:
    """The least budget of ``grid`` past which no method gains more than ``tolerance``.

    Args:
      curves: :func:`success_by_steps` output.
      grid: its budgets.
      tolerance: success fraction (e.g. 0.005 for half a percentage point).

    Returns:
      The smallest T' with ``curve[-1] - curve[T'] <= tolerance`` for every method.
    """
    for i, t in enumerate(grid):
        if all(c[-1] - c[i] <= tolerance for c in curves.values()):
            return int(t)
    return int(grid[-1])


def auto_steps(scene, margin: float = BUDGET_MARGIN, floor: int = BUDGET_FLOOR) -> int:
    """Default episode budget of ``scene`` (control steps), from its path length.

    ``T = max(floor, ceil(margin * L / (v * CONTROL_DT)))`` with ``L = |robot - target| +
    |target - goal|`` and ``v = BUDGET_SPEED_FRACTION * max_speed`` of the scene's robot.
    """
    if margin <= 0:
        raise ValueError(f"margin: must be positive, got {margin}")
    target = scene.objects[scene.target]
    robot = np.array([scene.robot.x, scene.robot.y])
    t = np.array([target.x, target.y])
    goal = np.array([scene.goal.x, scene.goal.y])
    length = float(np.linalg.norm(t - robot) + np.linalg.norm(goal - t))
    speed = BUDGET_SPEED_FRACTION * float(scene.robot.resolved_params().max_speed)
    return max(int(floor), math.ceil(margin * length / (speed * CONTROL_DT)))


def plot_success_by_steps(curves: dict[str, list[float]], grid: Sequence[int], path,
                          study_steps: int | None = None) -> None:
    """Success-vs-T curves of every method to ``path`` (PNG; no pyplot, no global backend)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 4))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for method, c in curves.items():
        ax.plot(grid, [100 * x for x in c], label=method)
    if study_steps is not None:
        ax.axvline(study_steps, color="0.5", ls="--", lw=1, label=f"T = {study_steps}")
    ax.set_xlabel("episode budget T (control steps of 0.1 s)")
    ax.set_ylabel("success within T (%)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
