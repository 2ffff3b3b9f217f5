"""One unit of a study: a method on the scenes of one template, in batched calls.

:func:`unit_episodes` builds the unit's planner, compiles one batched episode function
and yields the ``episodes.jsonl`` rows of its scenes as each batch ends; the local run
(:func:`rmpc_jax.study.evaluate.run_study`) and the Ray tasks (:mod:`rmpc_jax.study.cluster`)
both run their scenes through it. Why a unit's planner, T and batch size follow from its
whole group of scenes: :mod:`rmpc_jax.study.evaluate`, "Reproducibility" and "Budgets".
"""

from __future__ import annotations

import socket
import sys
import time
from collections.abc import Callable, Iterator

import numpy as np

from rmpc_jax.study import budget, provenance, runner
from rmpc_jax.study.batching import batch_size
from rmpc_jax.study.config import EvalConfig
from rmpc_jax.study.methods import method_index, planner_config
from rmpc_jax.study.rows import episode_row, world_fields


def scene_budget(item: dict, cfg: EvalConfig) -> int:
    """T of one scene: ``cfg.world.steps``, or its own :func:`~rmpc_jax.study.budget.auto_steps`."""
    return budget.auto_steps(item["obj"]) if cfg.world.steps == "auto" else cfg.world.steps


def unit_steps(cfg: EvalConfig, group: list[dict]) -> int:
    """T of a unit: the longest budget of its scenes (each episode is cut at its own)."""
    return max(scene_budget(it, cfg) for it in group)


def unit_batch(cfg: EvalConfig, method: str, group: list[dict], nv: int, devices: list) -> int:
    """The batch size of a unit (:func:`rmpc_jax.study.batching.batch_size`) on ``devices``.

    Args:
      cfg: the study.
      method: the unit's method.
      group: every scene item of the unit's template.
      nv: degrees of freedom of the unit's model (:func:`model_dofs`).
      devices: the local devices each batch is sharded over.
    """
    return batch_size(cfg, method, len(group), nv, len(devices), devices[0].platform == "cpu")


def model_dofs(cfg: EvalConfig, item: dict) -> int:
    """``nv`` of a scene's planning model, from its MJCF alone (no JAX, no MJX model)."""
    import mujoco

    from rmpc_jax.scene import scene_mjcf

    xml = scene_mjcf(item["obj"], "planar", posed=False, keyframe=False,
                     table_friction=cfg.world.table_friction)  # fmt: skip
    return mujoco.MjModel.from_xml_string(xml).nv


def unit_episodes(cfg: EvalConfig, method: str, group: list[dict], todo: list[dict], devices: list,
                  compiled: dict | None = None, planners: dict | None = None,
                  status: Callable[[str], object] | None = None,
                  watch: runner.ParentWatch | None = None) -> Iterator[dict]:  # fmt: skip
    """The ``episodes.jsonl`` rows of ``todo``'s episodes, yielded as each batch ends.

    The unit's planner, T and batch size follow from its whole ``group``, never from
    ``todo``, so that any subset of its scenes (what a resumed run has left, a chunk of a
    cluster run, :mod:`rmpc_jax.study.cluster`) runs as it does in the whole unit.

    Args:
      cfg: the study.
      method: the unit's method.
      group: every scene item of the unit's template, in the run's order.
      todo: the items of ``group`` to run, in that order.
      devices: the local devices each batch is sharded over (:func:`rmpc_jax.study.batching.select_devices`).
      compiled: ``{scene index: CompiledScene}``, filled as scenes compile (None: a new one).
      planners: ``{(method, template key): (planner, jitted function)}``, kept by a caller
        that runs several parts of a unit in one process so that the unit compiles once
        (None: build and compile here).
      status: called with a short status text (the progress bar's postfix).
      watch: checked before each batch (a ``--workers`` part whose parent is gone stops).
    """
    import jax

    from rmpc_jax.loop import (
        PerturbedWorld,
        cut_episode,
        episode_fn,
        run_host_episodes,
        shard_scenes,
        stack_params,
    )
    from rmpc_jax.loop.perception import perception_hook
    from rmpc_jax.planners import make_planner, scene_params
    from rmpc_jax.scene import compile_scene
    from rmpc_jax.scene.compile import PlanSolver

    if not todo:
        return
    compiled = {} if compiled is None else compiled
    status = status or (lambda text: None)
    nd = len(devices)

    solver = None if cfg.planner.plan_solver is None else PlanSolver.parse(cfg.planner.plan_solver)

    def compiled_of(it):
        if it["scene"] not in compiled:
            compiled[it["scene"]] = compile_scene(it["obj"], prune_obstacle_pairs=cfg.planner.prune_pairs,
                                                  table_friction=cfg.world.table_friction,
                                                  plan_solver=solver)  # fmt: skip
        return compiled[it["scene"]]

    mi = method_index(method)
    tkey = group[0]["obj"].template_key()
    # One batch size per unit, from the unit's full scene count: the last chunk is
    # padded to it, so every chunk (and a resumed run) reuses the one compiled call.
    first = compiled_of(group[0])
    size = unit_batch(cfg, method, group, first.mj_model.nv, devices)
    # One static T per unit: the longest budget of its scenes; each scene's episode is
    # then cut at its own budget (loop.cut_episode), which the closed loop allows.
    budgets = {it["scene"]: scene_budget(it, cfg) for it in group}
    T = unit_steps(cfg, group)
    # What made the rows, recorded in each: a resumed run refuses to mix other T or batch
    # sizes into a unit (rmpc_jax.study.evaluate), and a reader sees the host and code.
    made = {"T": T, "batch": size, "host": socket.gethostname(),
            "code": provenance.fingerprint(provenance.code_version())}  # fmt: skip
    if planners is not None and (method, tkey) in planners:
        planner, fn = planners[method, tkey]
    else:
        planner = make_planner(first, method, pose_approach=cfg.planner.pose_approach,
                               push_plan=cfg.planner.push_plan, reposition=cfg.planner.reposition,
                               **planner_config(method, cfg, T))  # fmt: skip
        status(f"{method} / {len(tkey[1])} objects: compiling")
        if cfg.world.world == "ideal":
            fn = jax.jit(jax.vmap(episode_fn(planner, T)))
        else:
            fn = jax.jit(jax.vmap(planner.step))
        if planners is not None:
            planners[method, tkey] = planner, fn
    if cfg.run.part is not None:
        print(f"{time.strftime('%H:%M:%S')} {method} {tkey}: {len(todo)} scenes, batch {size}",
              file=sys.stderr, flush=True)  # fmt: skip
    for b in range(0, len(todo), size):
        if watch is not None:
            watch.check()
        chunk = todo[b : b + size]
        padded = chunk + [chunk[-1]] * (size - len(chunk))
        comp = [compiled_of(it) for it in padded]
        keys = jax.numpy.stack([
            jax.random.fold_in(jax.random.PRNGKey(cfg.world.seed), 1000 * it["scene"] + mi)
            for it in padded])  # fmt: skip
        params = stack_params([scene_params(c) for c in comp])
        t0 = time.time()
        if cfg.world.world == "ideal":
            batch_in = (params, keys)
            if nd > 1:
                batch_in = shard_scenes(batch_in, devices)
            logs = fn(*batch_in)
            jax.block_until_ready(logs.success)
            worlds = None
        else:
            # Worlds for the chunk only: the padding rows plan for copies of the last
            # world's observation (run_host_episodes), which is what copies of that
            # world would show, at none of their simulation and rendering.
            real = comp[: len(chunk)]
            rngs = [np.random.default_rng([cfg.world.seed, it["scene"]]) for it in chunk]
            worlds = [PerturbedWorld(c, r, planner.spec.substeps, noise=cfg.world.pose_noise)
                      for c, r in zip(real, rngs)]  # fmt: skip
            # A planner that never reads its observation (open_loop) is not perceived:
            # its episodes are the same, at none of the rendering (Planner.observes).
            hooks = ([perception_hook(c, r, true_yaw=cfg.world.true_yaw) for c, r in zip(real, rngs)]
                     if cfg.world.perception and planner.observes else None)  # fmt: skip
            logs = run_host_episodes(planner, worlds, T, keys, params,
                                     step_fn=fn, on_step=hooks)  # fmt: skip
        wall = (time.time() - t0) / len(chunk)
        for k, (it, c) in enumerate(zip(chunk, comp[: len(chunk)])):
            log, j = logs, k
            if budgets[it["scene"]] < T:  # this scene's own budget ends it earlier
                one = jax.tree_util.tree_map(lambda x: np.asarray(x)[k], logs)  # noqa: B023
                cut = cut_episode(one, c.arrays.goal, c.arrays.tolerance, c.object_qpos,
                                  budgets[it["scene"]])  # fmt: skip
                log, j = jax.tree_util.tree_map(lambda x: np.asarray(x)[None], cut), 0
            row = {**episode_row(it, method, cfg.world.world, log, j, c, wall), **made}
            if cfg.world.steps == "auto":
                row["budget"] = budgets[it["scene"]]
            if worlds is not None:
                row.update(world_fields(worlds[k], log, j))
            yield row
        status(f"{method}")
