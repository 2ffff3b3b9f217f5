"""The ``episodes.jsonl`` row of one episode (:mod:`rmpc_jax.study.store` keeps them).

Rows are standard JSON: a ``final_distance`` that is not finite is written as ``null``.
"""

from __future__ import annotations

import math

import numpy as np


def episode_row(item: dict, method: str, world: str, log, k: int, compiled, wall: float) -> dict:
    """One ``episodes.jsonl`` line from row ``k`` of a batched :class:`EpisodeLog`.

    An ideal-world row says ``"diverged": true`` where its episode diverged
    (:mod:`rmpc_jax.loop.log`) and holds no ``diverged`` otherwise; a host world's rows
    hold it always, from :func:`world_fields`.
    """
    pick = lambda x: np.asarray(x)[k]  # noqa: E731
    qpos = pick(log.qpos)
    steps = int(pick(log.steps))
    oq = compiled.object_qpos
    rq = compiled.robot_qpos
    path = qpos[: steps + 1]
    row = {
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
        "final_distance": finite_or_none(pick(log.final_distance)),
        "nan_count": int(pick(log.nan_count)),
        "tied_steps": int(pick(log.tied_steps)),
        "wall_s": round(wall, 3),
        "order": list(compiled.order),
        "robot_path": np.round(path[:, rq[:2]], 4).tolist(),
        "target_path": np.round(path[:, oq[0, :2]], 4).tolist(),
        "objects_final": np.round(path[-1][oq], 4).tolist(),
    }
    if world == "ideal" and bool(pick(log.diverged)):
        row["diverged"] = True
    return row


def finite_or_none(x) -> float | None:
    """``float(x)``, or None where it is not finite (JSON has no NaN or infinity)."""
    x = float(x)
    return x if math.isfinite(x) else None


def world_fields(world, log, k: int) -> dict:
    """The host world's fields of row ``k``: tipped objects, MuJoCo's resets, divergence."""
    return {
        "tipped": int(world.tipped().sum()),
        "world_resets": world.resets,
        "diverged": bool(np.asarray(log.diverged)[k]),
    }
