"""Planners: RMPC and its baselines, each an ``(init, step)`` pair built by :func:`make_planner`.

Methods: ``rmpc`` (sampled RMPflow weights + MJX look-ahead), ``rmp`` (fixed weights),
``mpc`` (sampled command sequences + the same look-ahead), ``open_loop`` (MPC once over the
whole episode, replayed blindly) and ``direct`` (straight push, obstacles ignored).
"""

from __future__ import annotations

import dataclasses
import inspect

from rmpc_jax.constants import METHODS
from rmpc_jax.physics.rollout import DEFAULT_SUBSTEPS
from rmpc_jax.planners import direct, fixed, mpc, rmpc
from rmpc_jax.planners.base import Planner, SceneParams, Spec, make_spec, scene_params
from rmpc_jax.planners.defaults import PAPER, STUDY, planner_defaults
from rmpc_jax.planners.observation import Observation, observe
from rmpc_jax.planners.push_plan import with_push_plan

# The methods that re-read the goal every step and so follow a push plan's sub-goal
# (open_loop plans once; direct pushes straight at the goal by definition).
PLANNED = ("rmpc", "rmp", "mpc")

# method -> (builder(spec, params0, **config), the dataclass its ``**config`` fills, if any)
_BUILDERS = {
    "rmpc": (rmpc.make, rmpc.RmpcConfig),
    "rmp": (fixed.make, None),
    "mpc": (mpc.make_mpc, mpc.MpcConfig),
    "open_loop": (mpc.make_open_loop, mpc.MpcConfig),
    "direct": (direct.make, None),
}

__all__ = [
    "METHODS",
    "PAPER",
    "PLANNED",
    "STUDY",
    "Observation",
    "Planner",
    "SceneParams",
    "Spec",
    "config_keys",
    "make_planner",
    "make_spec",
    "observe",
    "planner_defaults",
    "scene_params",
]


def config_keys(method: str) -> tuple[str, ...]:
    """The settings ``make_planner(compiled, method, **config)`` accepts for ``method``."""
    if method not in _BUILDERS:
        raise ValueError(f"method: unknown {method!r}; known: {', '.join(METHODS)}")
    builder, config_cls = _BUILDERS[method]
    params = list(inspect.signature(builder).parameters.values())[2:]  # after spec, params0
    keys = [p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
    if config_cls is not None:
        keys += [f.name for f in dataclasses.fields(config_cls) if f.name not in keys]
    return tuple(keys)


def make_planner(compiled, method: str, substeps: int = DEFAULT_SUBSTEPS,
                 pose_approach: bool | None = None, lookahead_substeps: int | None = None,
                 push_plan: bool = False, reposition: bool = False, **config) -> Planner:
    """Build planner ``method`` for a compiled scene's template.

    Args:
      compiled: a :class:`rmpc_jax.scene.CompiledScene`; its params are the default for
        ``init``; other scenes of the same template pass theirs to ``init(key, params)``.
      method: one of :data:`METHODS`.
      substeps: physics steps per control step.
      pose_approach: the RC car approaches along Reeds–Shepp paths in the plan's gear
        (:class:`Spec`); None (the default): on for a robot that turns, off otherwise;
        False: the point attractor.
      lookahead_substeps: S_L, the look-ahead's physics steps per control step, each of
        ``dt / S_L`` (:class:`Spec`; ``rmpc`` and ``mpc``); None: ``substeps``.
      push_plan: plan push legs round the obstacles every step and run the planner toward
        the first leg's end (:mod:`rmpc_jax.planners.push_plan`; the methods of
        :data:`PLANNED`, the others ignore it).
      reposition: with ``push_plan``, a car's via poses (:func:`with_push_plan`).
      **config: method settings (:func:`config_keys`), e.g. ``samples`` (K) and
        ``horizon`` (H) for ``rmpc``. Those left out that the robot kind's study settings
        name (:data:`STUDY`: K, H, search, iterations and reward weight of ``rmpc``; K and H
        of ``mpc``; K of ``open_loop``; the car's escape, where it has the pose approach)
        take them (:func:`planner_defaults`); for the pusher
        ``rmpc`` is then K = 32, H = 40, a cross-entropy search of 3 look-aheads per step and
        the obstacles' motion weighed twice; ``**PAPER`` gives the paper's plain RMPC. With
        ``backend="c"`` or ``"warp"`` the look-ahead's C model ``mj_model`` defaults to
        ``compiled.lookahead_mj_model``.

    Returns:
      A :class:`Planner` ``(init, step, spec)``; jit it as :mod:`rmpc_jax.planners.base`
      shows, or take it jitted from :func:`rmpc_jax.loop.jit_planner`.

    Raises:
      ValueError: for an unknown method or config key, or an invalid setting.
    """
    known = config_keys(method)
    unknown = [k for k in config if k not in known]
    if unknown:
        raise ValueError(
            f"config: unknown {', '.join(map(repr, unknown))} for {method!r}; known: {', '.join(known)}"
        )
    spec = make_spec(compiled, substeps, pose_approach, lookahead_substeps)
    # The escape drives the pose approach: none without it.
    defaults = planner_defaults(compiled.robot.name, method, config, spec.pose_approach)
    config = {**defaults, **config}
    if config.get("backend") in ("c", "warp") and config.get("mj_model") is None:
        config["mj_model"] = compiled.lookahead_mj_model
    if not isinstance(push_plan, bool):
        raise ValueError(f"push_plan: must be True or False, got {push_plan!r}")
    if not isinstance(reposition, bool):
        raise ValueError(f"reposition: must be True or False, got {reposition!r}")
    if reposition and not push_plan:
        raise ValueError("reposition: only with push_plan=True")
    planner = _BUILDERS[method][0](spec, scene_params(compiled), **config)
    return with_push_plan(planner, reposition) if push_plan and method in PLANNED else planner
