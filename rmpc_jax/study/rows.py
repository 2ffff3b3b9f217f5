"""The ``episodes.jsonl`` row of one episode (:mod:`rmpc_jax.study.store` keeps them)."""

from __future__ import annotations

import numpy as np


def episode_row(item: dict, method: str, world: str, log, k: int, compiled, wall: float) -> dict:
    """One ``episodes.jsonl`` line from row ``k`` of a batched :class:`EpisodeLog`."""
    pick = lambda x: np.asarray(x)[k]  # noqa: E731
    qpos = pick(log.qpos)
    steps = int(pick(log.steps))
    oq = compiled.object_qpos
    rq = compiled.robot_qpos
    path = qpos[: steps + 1]
    return {
        "scene": item["scene"],
        "seed": item["seed"],
        "method": method,
        "world": world,
        "template": "/".join([compiled.template[0], *compiled.template[1]]),
        "num_objects": compiled.num_objects,
        "success": bool(pick(log.success)),
        "steps": steps,
        "collision_events": int(pick(log.collision_events)),
        "collision_ratio": float(pick(log.collision_ratio)),
        "final_distance": float(pick(log.final_distance)),
        "nan_count": int(pick(log.nan_count)),
        "wall_s": round(wall, 3),
        "order": list(compiled.order),
        "robot_path": np.round(path[:, rq[:2]], 4).tolist(),
        "target_path": np.round(path[:, oq[0, :2]], 4).tolist(),
        "objects_final": np.round(path[-1][oq], 4).tolist(),
    }


def world_fields(world, log, k: int) -> dict:
    """The host world's fields of row ``k``: tipped objects, MuJoCo's resets, divergence."""
    return {
        "tipped": int(world.tipped().sum()),
        "world_resets": world.resets,
        "diverged": bool(np.asarray(log.diverged)[k]),
    }
