"""The closed loop: a planner drives a world for up to T control steps.

Every world observes its state as the planners' input,
:class:`rmpc_jax.planners.Observation`. Modules, in the order an episode uses them:

* ``log``         – :class:`EpisodeLog` and :func:`summarize`, the paper's statistics;
* ``scan``        – :func:`episode_fn`, the whole MJX episode as one loop that success ends;
* ``jitted``      – :func:`jit_planner` and :func:`jit_episode`, the one place that jits,
  once per planner;
* ``mjx_world``   – the ideal world: :func:`run_episode`, :func:`run_episodes` (S scenes of a
  template at once), :class:`MjxWorld`, :func:`stack_params`, :func:`shard_scenes`;
* ``host``        – host worlds (:class:`PerturbedWorld`, C MuJoCo) and the Python loop
  around the jitted planner: :func:`run_host_episode`, :func:`run_host_episodes`.
"""

from rmpc_jax.loop.host import (
    DIVERGED_MARGIN,
    DIVERGED_SPEED,
    PERTURBATION,
    POS_NOISE,
    YAW_NOISE,
    PerturbedWorld,
    run_host_episode,
    run_host_episodes,
)
from rmpc_jax.loop.jitted import MAX_PLANNERS, JittedPlanner, jit_episode, jit_physics, jit_planner
from rmpc_jax.loop.log import (
    MOVE_THRESHOLD,
    TURN_THRESHOLD,
    EpisodeLog,
    cut_episode,
    planner_nan_count,
    summarize,
)
from rmpc_jax.loop.mjx_world import MjxWorld, run_episode, run_episodes, shard_scenes, stack_params
from rmpc_jax.loop.scan import episode_fn

__all__ = [
    "cut_episode",
    "DIVERGED_MARGIN",
    "DIVERGED_SPEED",
    "MAX_PLANNERS",
    "MOVE_THRESHOLD",
    "PERTURBATION",
    "POS_NOISE",
    "TURN_THRESHOLD",
    "YAW_NOISE",
    "EpisodeLog",
    "JittedPlanner",
    "MjxWorld",
    "PerturbedWorld",
    "episode_fn",
    "jit_episode",
    "jit_physics",
    "jit_planner",
    "planner_nan_count",
    "run_episode",
    "run_episodes",
    "run_host_episode",
    "run_host_episodes",
    "shard_scenes",
    "stack_params",
    "summarize",
]
