"""The planners' default settings per robot kind: the study's, chosen on development scenes.

One table, :data:`STUDY`, that :func:`rmpc_jax.planners.make_planner`, ``sim_eval``
(:class:`rmpc_jax.study.config.EvalConfig`) and the docs read: a setting left out takes the
value of the scene's robot kind (:func:`planner_defaults`). The paper's plain RMPC, one draw
of K = 64 weight vectors over H = 20 with the paper's reward, is :data:`PAPER`:
``make_planner(compiled, "rmpc", **PAPER)``; ``search="sample"`` alone keeps the robot's K,
H and reward weight with the paper's single draw.

* ``pusher``: K = 32, H = 40, RMPC with a cross-entropy search of 3 look-aheads per step,
  the obstacles' motion weighed twice in the reward (docs/results.md, "Development
  scenes").
* ``rccar``: K = 16, H = 24, RMPC with the paper's single draw of K weight vectors, the
  paper's reward and the escape from a stall after 50 still control steps (docs/rccar.md,
  "Development scenes", "Stalls at the hand-over", "A longer look-ahead"). A car step at
  these settings rolls out 384 look-ahead control steps, against the pusher's
  3 x 32 x 40 = 3840.
"""

from __future__ import annotations

# The table lives in rmpc_jax.constants, which imports nothing heavy (the command lines' help).
from rmpc_jax.constants import CEM_ITERATIONS, STUDY, StudySettings  # noqa: F401

PAPER = {"samples": 64, "horizon": 20, "search": "sample", "iterations": 1, "disturbance": 1.0}


def planner_defaults(robot: str, method: str, given=(), pose_approach: bool = True) -> dict:
    """The :data:`STUDY` settings that ``method`` on ``robot`` takes where ``given`` has none.

    The one defaulting rule of the planners' settings: ``make_planner`` and the study's
    :class:`rmpc_jax.study.config.EvalConfig` both fill theirs here. ``rmpc`` takes K, H,
    the search, the reward's disturbance weight and, with the ``"sample"`` search and the
    pose approach (``pose_approach``), the escape (where the table has one); its
    iterations follow the search in use (the table's for the table's ``"cem"`` search,
    :data:`CEM_ITERATIONS` for another ``"cem"``, 1 for ``"sample"``). ``mpc`` takes K and
    H, ``open_loop`` K. Keys in ``given`` (the caller's settings) are left out, and so is
    everything for a robot kind without a row or a method without such settings.

    Returns:
      ``{name: value}`` to add to the caller's settings.
    """
    if robot not in STUDY:
        return {}
    s = STUDY[robot]
    if method == "rmpc":
        search = given["search"] if "search" in given else s.search
        if search != "cem":
            iterations = 1
        else:
            iterations = s.iterations if search == s.search else CEM_ITERATIONS
        out = {"samples": s.samples, "horizon": s.horizon, "search": search,
               "iterations": iterations, "disturbance": s.disturbance}  # fmt: skip
        if s.escape_after and search == "sample" and pose_approach:
            out["escape_after"] = s.escape_after
    elif method == "mpc":
        out = {"samples": s.samples, "horizon": s.horizon}
    elif method == "open_loop":
        out = {"samples": s.samples}
    else:
        return {}
    return {k: v for k, v in out.items() if k not in given}


def study_settings(robot: str) -> StudySettings:
    """The :data:`STUDY` settings of robot kind ``robot``.

    Raises:
      ValueError: an unknown robot kind.
    """
    if robot not in STUDY:
        raise ValueError(f"robot: no study settings for {robot!r}; known: {', '.join(STUDY)}")
    return STUDY[robot]
