"""Closed-loop episodes (kept for old imports): the names now live in :mod:`rmpc_jax.loop`."""

from rmpc_jax.loop.host import run_host_episode, run_host_episodes
from rmpc_jax.loop.log import MOVE_THRESHOLD, TURN_THRESHOLD, EpisodeLog, summarize
from rmpc_jax.loop.mjx_world import MjxWorld, run_episode, run_episodes, shard_scenes, stack_params
from rmpc_jax.loop.observation import Observation
from rmpc_jax.loop.scan import episode_fn

__all__ = [
    "MOVE_THRESHOLD",
    "TURN_THRESHOLD",
    "EpisodeLog",
    "MjxWorld",
    "Observation",
    "episode_fn",
    "run_episode",
    "run_episodes",
    "run_host_episode",
    "run_host_episodes",
    "shard_scenes",
    "stack_params",
    "summarize",
]
