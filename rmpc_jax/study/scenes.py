"""The scenes of a study: the held-out ones, those of ``--scene-seeds``, or a scenes file.

:func:`load_scenes` draws or reads them for an :class:`~rmpc_jax.study.config.EvalConfig`
and refuses, naming the flag, a scene whose ``--steps auto`` budget passes the cap.
"""

from __future__ import annotations

import json

from rmpc_jax.constants import DEFAULT_SCENES
from rmpc_jax.study.budget import capped_auto_steps
from rmpc_jax.study.config import ConfigError, EvalConfig


def load_scenes(cfg: EvalConfig) -> list[dict]:
    """The evaluation scenes as ``{"scene": i, "seed": s or None, "obj": Scene}``.

    Raises:
      ConfigError: an unreadable or invalid ``scenes_file``, too few held-out scenes, or a
        scene whose budget would pass the cap (:func:`check_budgets`).
    """
    items = _scenes(cfg)
    check_budgets(cfg, items)
    return items


def check_budgets(cfg: EvalConfig, items: list[dict]) -> None:
    """Refuse a scene whose ``--steps auto`` budget would pass :data:`~rmpc_jax.study.budget.MAX_STEPS`.

    Raises:
      ConfigError: naming the scene (its place in ``scenes_file``, or its held-out seed).
    """
    if cfg.world.steps != "auto":
        return  # a fixed --steps is checked by EvalConfig
    for it in items:
        try:
            capped_auto_steps(it["obj"])
        except ValueError as e:
            where = (f"--scenes-file: scenes[{it['scene']}]" if it["seed"] is None
                     else f"--scenes: scene {it['scene']} (seed {it['seed']})")  # fmt: skip
            raise ConfigError(f"{where}: {e}") from None


def _scenes(cfg: EvalConfig) -> list[dict]:
    """The scenes of :func:`load_scenes`, their budgets unchecked."""
    from rmpc_jax.scene import HELDOUT_SEED_START, HELDOUT_SEEDS, Scene, random_scene

    w = cfg.world
    if w.scenes_file is not None:
        try:
            raw = json.loads(w.scenes_file.read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise ConfigError(f"--scenes-file: cannot read {w.scenes_file}: {e}") from None
        if not isinstance(raw, list):
            raise ConfigError("--scenes-file: expected a JSON list of scenes")
        items = []
        for i, r in enumerate(raw):
            try:
                items.append({"scene": i, "seed": None, "obj": Scene.from_dict(r)})
            except ValueError as e:
                raise ConfigError(f"--scenes-file: scenes[{i}]: {e}") from None
        return items[: w.scenes] if w.scenes else items
    if w.scene_seeds is not None:
        seeds = w.scene_seeds[: w.scenes] if w.scenes else w.scene_seeds
        return [{"scene": i, "seed": s, "obj": random_scene(s, num_objects=w.num_objects, robot=w.robot)}
                for i, s in enumerate(seeds)]  # fmt: skip
    n = w.scenes or DEFAULT_SCENES
    items, seed = [], HELDOUT_SEED_START
    first_template = None
    while len(items) < n:
        if seed >= HELDOUT_SEEDS.stop:
            raise ConfigError(f"--scenes: only {len(items)} held-out scenes (of {len(HELDOUT_SEEDS)})"
                              + (" match the first template" if w.single_template else ""))  # fmt: skip
        s = random_scene(seed, num_objects=w.num_objects, robot=w.robot)
        key = s.template_key()
        first_template = first_template or key
        if not w.single_template or key == first_template:
            items.append({"scene": len(items), "seed": seed, "obj": s})
        seed += 1
    return items
