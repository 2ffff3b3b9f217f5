"""Each method's planner settings in a study, and how its planner keys are drawn.

:func:`planner_config` gives the :func:`rmpc_jax.planners.make_planner` settings of a method
under an :class:`~rmpc_jax.study.config.EvalConfig` (the look-ahead's back end resolved by
:func:`resolve_backend`); :func:`check_planner_keys` refuses to resume a run whose keys were
drawn otherwise than :data:`~rmpc_jax.study.config.PLANNER_KEYS`.
"""

from __future__ import annotations

import pathlib

from rmpc_jax.planners import METHODS
from rmpc_jax.planners.defaults import CEM_ITERATIONS
from rmpc_jax.study.config import PLANNER_KEYS, ConfigError, EvalConfig


def resolve_backend(backend: str, batch: int = 1, devices: int | None = None, say=None) -> str:
    """``"auto"`` to the fastest installed back end that runs this study; others as given.

    :func:`rmpc_jax.physics.backend.fastest_backend`: ``"warp"`` where JAX and Warp see an
    NVIDIA GPU and warp-lang is installed (and the study steps one scene per call on one
    device, ``batch`` 1: else ``"mjx"``), else ``"c"`` where JAX's default device is a CPU,
    else ``"mjx"``. ``say(text)``, if given, is told which and why. Starts JAX's backend:
    call it after ``XLA_FLAGS`` are set.
    """
    if backend != "auto":
        return backend
    from rmpc_jax.physics.backend import fastest_backend

    picked, why = fastest_backend()
    if picked == "warp" and (batch != 1 or devices not in (None, 1)):
        picked, why = "mjx", f"{why}, but Warp steps one scene per call and this run batches more"
    if say is not None:
        say(f"--backend auto: {picked} ({why})")
    return picked


def search_config(search: str, iterations: int | None = None, elites: int | None = None) -> dict:
    """Rmpc's :func:`rmpc_jax.planners.make_planner` search settings of these flags.

    ``iterations`` None: :data:`CEM_ITERATIONS` for ``"cem"``; ``elites`` None: the planner's.
    """
    if search != "cem":
        return {"search": search}
    out = {"search": search, "iterations": iterations or CEM_ITERATIONS}
    return out if elites is None else {**out, "elites": elites}


def planner_config(method: str, cfg: EvalConfig, steps: int | None = None) -> dict:
    """The :func:`rmpc_jax.planners.make_planner` settings of ``method``.

    ``steps``: the episode budget of the scenes it plans for (default ``cfg.world.steps``).
    """
    p = cfg.planner
    backend = resolve_backend(p.backend, cfg.run.batch, cfg.run.devices)
    look = {} if backend == "mjx" else {"backend": backend}
    if p.lookahead_substeps is not None:
        look["lookahead_substeps"] = p.lookahead_substeps
    if method == "rmpc":
        robust = ({"variants": p.variants, "variation": p.variation, "quantile": p.quantile}
                  if p.variants > 1 else {})  # fmt: skip
        return {"samples": p.samples, "horizon": p.horizon, "shaping": p.shaping,
                "disturbance": p.disturbance,
                "escape_after": p.escape_after,
                **({"tie_break": True} if p.tie_break else {}),
                **({"hold": p.hold} if p.hold is not None else {}),
                **search_config(p.search, p.iterations, p.elites), **robust, **look}  # fmt: skip
    if method == "mpc":
        return {"samples": p.samples, "horizon": p.horizon, **look}
    if method == "open_loop":
        return {"samples": p.samples, "steps": cfg.world.steps if steps is None else steps, **look}
    return {}


def method_index(method: str) -> int:
    """The index of ``method`` in :data:`rmpc_jax.planners.METHODS` (its planner-key stream)."""
    return METHODS.index(method)


def check_planner_keys(saved: dict, folder: pathlib.Path) -> None:
    """Refuse to resume a run whose planner keys were drawn otherwise than :data:`PLANNER_KEYS`.

    A run written before ``config.json`` recorded ``planner_keys`` drew each method's keys
    with its index in that run's ``--methods``; resuming it is safe only where every method
    has the same index in :data:`rmpc_jax.planners.METHODS` (e.g. all methods, in order).

    Raises:
      ConfigError: the resumed episodes would be drawn with other keys than the saved ones.
    """
    if saved.get("planner_keys") == PLANNER_KEYS:
        return
    listed = list(saved.get("methods") or [])
    moved = [m for i, m in enumerate(listed) if m in METHODS and METHODS.index(m) != i]
    if "planner_keys" in saved or moved:
        how = (f"as {saved['planner_keys']}" if "planner_keys" in saved
               else f"by each method's place in --methods {','.join(listed)}")  # fmt: skip
        raise ConfigError(f"--resume: {folder} drew its planner keys {how}, this version as "
                          f"{PLANNER_KEYS}; resuming would mix the two in one run: write to a "
                          "new --out")  # fmt: skip
