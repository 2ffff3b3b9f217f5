"""The episode budget T: success against T from one study, and a per-scene default budget.

A closed-loop episode does not depend on its budget until the budget ends it: the planner
sees only the current state and its own key, and success ends a trajectory (``steps`` is
the first success step + 1). So a study run once at a long T gives every method's success
at any shorter T': an episode succeeds within T' exactly when it succeeded at step
``steps <= T'``. The one exception is ``open_loop``, which optimises one command sequence
over the whole episode: its curve is the success of a T-step plan cut at T', not of a
T'-step plan.

:func:`auto_steps` is the budget of ``sim_eval --steps auto``: :data:`BUDGET_FACTOR` times the
control steps of the robot's path (robot to target, then target to goal) at its speed limit
(:func:`path_steps`), and at least the robot kind's ``BUDGET_FLOOR`` (the pusher 80 steps,
the RC car 450), so that a larger table or a robot that starts far away is not cut short.
A study's scene whose budget would pass :data:`MAX_STEPS` is refused (:func:`capped_auto_steps`).
:func:`fit_factor` chose the factor from a development run at a long T (docs/results.md,
"The episode budget T"); :func:`budget_rule` names the rule in a run's ``config.json``, so
that a resumed run never mixes two rules.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np

from rmpc_jax.constants import MAX_STEPS
from rmpc_jax.physics.rollout import DEFAULT_SUBSTEPS
from rmpc_jax.robots import ROBOTS
from rmpc_jax.scene.arrays import TIMESTEP

CONTROL_DT = DEFAULT_SUBSTEPS * TIMESTEP  # s per control step
BUDGET_FACTOR = 5.0  # on path_steps: fit_factor on development scenes (docs/results.md)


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


def path_length(scene) -> float:
    """``L = |robot - target| + |target - goal|`` of ``scene`` (m)."""
    target = scene.objects[scene.target]
    robot = np.array([scene.robot.x, scene.robot.y])
    t = np.array([target.x, target.y])
    goal = np.array([scene.goal.x, scene.goal.y])
    return float(np.linalg.norm(t - robot) + np.linalg.norm(goal - t))


def path_steps(scene) -> float:
    """Control steps of ``scene``'s path at the robot's speed limit.

    ``L / (v_max * CONTROL_DT)`` with ``L`` its :func:`path_length` and ``v_max`` the
    ``max_speed`` of the scene's robot.
    """
    return path_length(scene) / (float(scene.robot.resolved_params().max_speed) * CONTROL_DT)


def auto_steps(scene, factor: float = BUDGET_FACTOR, floor: int | None = None) -> int:
    """Default episode budget of ``scene`` (control steps), from its path length.

    ``T = max(floor, ceil(factor * path_steps(scene)))``; ``floor`` defaults to the scene's
    robot kind's ``BUDGET_FLOOR``.

    Raises:
      ValueError: for ``factor <= 0``.
    """
    if not factor > 0:
        raise ValueError(f"factor: must be positive, got {factor}")
    if floor is None:
        floor = scene.robot.kind_cls().BUDGET_FLOOR
    return max(int(floor), math.ceil(factor * path_steps(scene)))


def capped_auto_steps(scene) -> int:
    """:func:`auto_steps` of a study's ``scene``, at most :data:`MAX_STEPS`.

    Raises:
      ValueError: the scene's budget passes :data:`MAX_STEPS`; the message names
        ``--steps auto`` and the path that makes the budget.
    """
    want = BUDGET_FACTOR * path_steps(scene)
    if not want <= MAX_STEPS:  # also inf, from a vanishing max_speed
        shown = math.ceil(want) if math.isfinite(want) else want
        v = float(scene.robot.resolved_params().max_speed)
        raise ValueError(f"--steps auto: T = {shown} control steps ({BUDGET_FACTOR:g} x the "
                         f"{path_length(scene):.4g} m path robot -> target -> goal at {v:g} m/s), "
                         f"above MAX_STEPS = {MAX_STEPS} ({MAX_STEPS * CONTROL_DT:g} s, "
                         "rmpc_jax.study.budget): a study's episode is at most that long")  # fmt: skip
    return auto_steps(scene)


def budget_rule(factor: float = BUDGET_FACTOR) -> str:
    """The rule of :func:`auto_steps` as written to ``config.json`` (``budget_rule``)."""
    floors = ", ".join(f"{name} {kind.BUDGET_FLOOR}" for name, kind in ROBOTS.items())
    return f"max(floor, ceil({factor:g} * L / (v_max * {CONTROL_DT:g} s))); floor: {floors}"


def fit_factor(steps: Sequence[int], paths: Sequence[float], floor: int,
               coverage: float = 1.0) -> float:  # fmt: skip
    """The least factor with which :func:`auto_steps` keeps ``coverage`` of the successes.

    A success at step ``s`` on a scene of :func:`path_steps` ``p`` is kept by ``c`` when
    ``s <= max(floor, c p)``, that is when ``s <= floor`` or ``c >= s / p``; then the budget
    ``max(floor, ceil(c p))`` keeps it too. The fit is the least ``c`` that keeps at least
    ``coverage`` of them.

    Args:
      steps: (S,) the step counts of the successful episodes of a run at a long T.
      paths: (S,) :func:`path_steps` of their scenes.
      floor: the budget's floor.
      coverage: the fraction of the successes to keep, in (0, 1].

    Returns:
      The factor (0 when the floor alone keeps them).

    Raises:
      ValueError: for an empty or mismatched input, a path of 0 steps, or coverage
        outside (0, 1].
    """
    s, p = np.asarray(steps, float), np.asarray(paths, float)
    if s.ndim != 1 or s.shape != p.shape or s.size == 0:
        raise ValueError(f"steps, paths: must be two non-empty 1-D arrays of one length, "
                         f"got shapes {s.shape} and {p.shape}")  # fmt: skip
    if not np.all(p > 0):
        raise ValueError("paths: every path must be longer than 0 steps")
    if not 0 < coverage <= 1:
        raise ValueError(f"coverage: must lie in (0, 1], got {coverage}")
    need = np.sort(np.where(s <= floor, 0.0, s / p))
    return float(need[math.ceil(coverage * need.size) - 1])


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
