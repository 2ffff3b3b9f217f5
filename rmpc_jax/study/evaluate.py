"""The simulation study: every method on every scene, written to a resumable study folder.

:func:`run_study` takes an :class:`~rmpc_jax.study.config.EvalConfig` and writes into its
folder:

* ``episodes.jsonl``: one line per (scene, method) (:func:`rmpc_jax.study.rows.episode_row`),
  appended as each episode (or its batch) ends (:class:`rmpc_jax.study.store.EpisodeStore`);
* ``config.json`` and ``scenes.json``: the run's flags and scenes;
* the summary and figures of :mod:`rmpc_jax.study.report`, of every method with episodes
  in the folder: a study split over runs (``--methods``, ``--resume``) ends with one summary
  of all its methods.

The work comes in units, one per (method, template): a unit builds its planner, compiles
one batched episode function and runs its scenes in batches of one fixed size
(:func:`unit_episodes`). ``--cluster ray`` runs chunks of a unit's scenes, whole batches of
it, as Ray tasks (:mod:`rmpc_jax.study.cluster`).

Reproducibility. An episode depends only on the config and its scene, never on how the
run was scheduled:

* the planner key of (scene, method) is ``fold_in(PRNGKey(seed), 1000 * scene + m)`` with
  ``m`` the method's index in :data:`rmpc_jax.planners.METHODS`, whatever ``--methods``
  lists or in which order (``config.json`` records this as ``planner_keys``; an older run,
  which used the index in its own ``--methods``, is resumed only where the two agree);
* the perturbed world of a scene draws from ``default_rng([seed, scene])``, the same for
  every method;
* the batch size of a unit (:func:`rmpc_jax.study.batching.batch_size`) follows from its
  full scene count (and ``--batch``, ``--devices`` and the CPU cap), not from how many of
  its scenes a resumed run has left, so that a resumed run, every ``--workers`` layout (a
  unit is never split) and every ``--cluster ray`` chunk (whole batches of its unit, with
  the whole unit's planner) compiles the same shapes as an uninterrupted one. Batches are
  padded with copies of their last scene, and scenes of one batch do not interact. In the
  perturbed world the padding rows are planned for but not simulated or observed: they see
  the last world's observation (:func:`rmpc_jax.loop.run_host_episodes`).

Episodes do depend on the batch size itself (``--batch``, ``--devices``): XLA compiles a
different program per shape and floating-point results may differ in the last bits, which
contacts can amplify. On GPUs, XLA's autotuning (its kernel choices depend on timings) and
atomic scatter-adds (their order changes the sums) can make even reruns differ; the
``sim_eval`` command turns both off (``--deterministic``, on by default).

Budgets. With ``steps="auto"`` each scene gets its own T (:func:`scene_budget`). A unit
runs the longest of its scenes' budgets and cuts every episode at its own
(:func:`rmpc_jax.loop.cut_episode`): a closed-loop episode does not depend on its budget
before the budget ends it, except ``open_loop``, which plans over the unit's T.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
import sys
import time
from collections.abc import Callable, Iterator, Sequence

import numpy as np

from rmpc_jax.planners import METHODS
from rmpc_jax.study import batching, budget, provenance, report, runner, store
from rmpc_jax.study.batching import batch_size
from rmpc_jax.study.config import (
    ConfigError,
    EvalConfig,
    check_planner_keys,
    load_scenes,
    method_index,
    planner_config,
    resolve_backend,
)
from rmpc_jax.study.rows import episode_row, world_fields


def scene_budget(item: dict, cfg: EvalConfig) -> int:
    """T of one scene: ``cfg.steps``, or its own :func:`~rmpc_jax.study.budget.auto_steps`."""
    return budget.auto_steps(item["obj"]) if cfg.steps == "auto" else cfg.steps


# ----------------------------------------------------------------------------- run


def run_study(cfg: EvalConfig, items: list[dict] | None = None, command: Sequence[str] | None = None,
              progress: bool = True) -> dict | None:  # fmt: skip
    """Run the study of ``cfg``, writing results as they come.

    Args:
      cfg: the study.
      items: its scenes (default :func:`load_scenes`).
      command: the command line that runs this study (``cfg.workers > 1`` starts copies).
      progress: show a progress bar.

    Returns:
      The summary (:func:`rmpc_jax.study.report.write_summary`); None in a worker (``part``).

    Raises:
      ConfigError: a new run's folder already holds a run, or a resumed one's flags differ,
        or its recorded code differs from this code (without ``cfg.allow_code_change``;
        :mod:`rmpc_jax.study.provenance`).
    """
    if cfg.cluster == "ray":  # join or start Ray: the tasks' GPU share settles --backend auto
        from rmpc_jax.study import cluster

        cfg = cluster.connect(cfg)
    cfg = dataclasses.replace(cfg, backend=resolve_backend(cfg.backend))  # saved resolved
    out = cfg.folder()
    code, history = (provenance.code_version(), []) if cfg.part is None else (None, [])
    saved, done = None, 0
    if cfg.resume is None:
        try:
            store.check_new_folder(out)
        except ValueError as e:
            raise ConfigError(str(e)) from None
    elif cfg.part is None:
        try:
            saved = store.read_config(out)
            store.check_resume(saved, cfg.to_json(), out)
            done = len(store.EpisodeStore(out / store.EPISODES).done)
            history, warning = provenance.check_code(saved, code, out, done, cfg.allow_code_change)
        except ValueError as e:
            raise ConfigError(str(e)) from None
        check_planner_keys(saved, out)
        if warning:
            print(f"sim_eval: warning: {warning}", file=sys.stderr)
    items = load_scenes(cfg) if items is None else items
    out.mkdir(parents=True, exist_ok=True)
    scenes = {it["scene"]: it["obj"] for it in items}
    if cfg.part is None:
        store.write_config(out, {**cfg.to_json(), "code": code, "code_history": history,
                                 "hosts": provenance.hosts_after(saved, done)})  # fmt: skip
        store.write_atomic(out / "scenes.json", json.dumps([it["obj"].to_dict() for it in items]))
    episodes = store.EpisodeStore(out / store.EPISODES)
    groups: dict = {}
    for it in items:
        groups.setdefault(it["obj"].template_key(), []).append(it)
    units = [(m, t, len(g)) for m in cfg.methods for t, g in groups.items()]
    wanted = {(it["scene"], m) for it in items for m in cfg.methods}
    total, initial = len(wanted), len(episodes.done & wanted)
    if cfg.part is None:
        note = (" (quick default: first held-out scenes of one template; --scenes 500 for the study)"
                if cfg.quick else "")  # fmt: skip
        print(f"sim_eval: {len(items)} scenes in {len(groups)} template(s) x {len(cfg.methods)} "
              f"methods, world={cfg.world}, K={cfg.samples}, H={cfg.horizon}, T={cfg.steps}{note}",
              file=sys.stderr)  # fmt: skip
    if cfg.cluster == "ray":
        cluster.run_chunks(cfg, out, groups, episodes, wanted, progress=progress)
    elif cfg.workers > 1:
        if command is None:
            raise ValueError("command: workers > 1 needs the study's command line to start them")
        print(f"sim_eval: writing to {out}; {cfg.workers} worker processes", file=sys.stderr)
        runner.run_workers(command, cfg.workers, out, wanted)
        episodes.refresh()
    else:
        if cfg.part is not None:
            # Shared by what was left when the workers started: the file's first N rows
            # (runner.worker_command), the same for every worker.
            head = episodes.rows[: cfg.part[2]] if len(cfg.part) == 3 else []
            scene_ids = {t: [it["scene"] for it in g] for t, g in groups.items()}
            left = runner.units_left(units, scene_ids, {store.episode_key(r) for r in head})
            owner = runner.assign_units(left, cfg.part[1])
            units = [u for u, o in zip(units, owner) if o == cfg.part[0]]
        evaluate_units(cfg, out, units, groups, episodes, total, initial,
                       progress=progress and cfg.part is None)  # fmt: skip
    if cfg.part is not None:
        return None
    rows = [r for r in episodes.rows if r["scene"] in scenes]
    rows.sort(key=lambda r: r["scene"])  # the file's order is the schedule's: sum in scene order
    found = {r["method"] for r in rows}  # this run's methods first, then earlier runs' ones
    methods = (*cfg.methods, *(m for m in METHODS if m in found and m not in cfg.methods))
    summary = report.write_summary(out, rows, methods)
    report.plot_recall(out, rows, methods)
    report.plot_trajectories(out, rows, scenes, methods)
    longest = (max(int(r["budget"]) for r in rows) if cfg.steps == "auto" else cfg.steps)
    write_budget_curves(out, rows, longest)
    print(report.format_table(summary))
    return summary


def write_budget_curves(out: pathlib.Path, rows: list[dict], longest: int) -> dict:
    """``success_by_steps.json`` and ``.png``: each method's success within every budget.

    The grid runs from 1 to ``longest``, the run's longest budget; ``saturation`` is the least budget
    past which no method gains more than half a percentage point
    (:func:`rmpc_jax.study.budget.saturation_steps`). A scene whose own budget is shorter
    counts with its result at that budget.
    """
    grid = list(range(1, longest + 1))
    curves = budget.success_by_steps(rows, grid)
    sat = budget.saturation_steps(curves, grid, 0.005)
    doc = {"grid": grid, "success": curves, "saturation": sat, "saturation_tolerance": 0.005}
    (out / "success_by_steps.json").write_text(json.dumps(doc))
    budget.plot_success_by_steps(curves, grid, out / "success_by_steps.png", sat)
    return doc


def evaluate_units(cfg: EvalConfig, out: pathlib.Path, units: list[tuple], groups: dict,
                   episodes: store.EpisodeStore, total: int, initial: int,
                   progress: bool = True) -> None:  # fmt: skip
    """Run the episodes of ``units`` not yet in ``episodes``, appending rows as they finish.

    Args:
      cfg: the study.
      out: its folder.
      units: ``(method, template key, scene count)`` to run.
      groups: ``{template key: [scene item, ...]}``.
      episodes: the run's store.
      total: episodes of the whole run (progress bar).
      initial: episodes already done (progress bar).
      progress: show a progress bar.
    """
    from tqdm import tqdm

    devices = batching.select_devices(cfg.devices)
    watch = runner.ParentWatch() if cfg.part is not None else None
    if cfg.part is None:
        print(f"sim_eval: writing to {out}; devices: {len(devices)} x {devices[0].device_kind}",
              file=sys.stderr)  # fmt: skip
    bar = tqdm(total=total, initial=initial, desc="episodes", unit="ep", disable=not progress)
    compiled: dict = {}  # scene index -> CompiledScene, shared by the units
    for method, tkey, _ in units:
        group = groups[tkey]
        todo = [it for it in group if (it["scene"], method) not in episodes.done]
        for row in unit_episodes(cfg, method, group, todo, devices, compiled,
                                 status=bar.set_postfix_str, watch=watch):  # fmt: skip
            if episodes.append(row):
                bar.update(1)
    bar.close()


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

    if not todo:
        return
    compiled = {} if compiled is None else compiled
    status = status or (lambda text: None)
    nd = len(devices)

    def compiled_of(it):
        if it["scene"] not in compiled:
            compiled[it["scene"]] = compile_scene(it["obj"], prune_obstacle_pairs=cfg.prune_pairs,
                                                  table_friction=cfg.table_friction)  # fmt: skip
        return compiled[it["scene"]]

    mi = method_index(method)
    tkey = group[0]["obj"].template_key()
    # One batch size per unit, from the unit's full scene count: the last chunk is
    # padded to it, so every chunk (and a resumed run) reuses the one compiled call.
    first = compiled_of(group[0])
    size = batch_size(cfg, method, len(group), first.mj_model.nv, nd, devices[0].platform == "cpu")
    # One static T per unit: the longest budget of its scenes; each scene's episode is
    # then cut at its own budget (loop.cut_episode), which the closed loop allows.
    budgets = {it["scene"]: scene_budget(it, cfg) for it in group}
    T = max(budgets.values())
    if planners is not None and (method, tkey) in planners:
        planner, fn = planners[method, tkey]
    else:
        planner = make_planner(first, method, pose_approach=cfg.pose_approach,
                               **planner_config(method, cfg, T))  # fmt: skip
        status(f"{method} / {len(tkey[1])} objects: compiling")
        if cfg.world == "ideal":
            fn = jax.jit(jax.vmap(episode_fn(planner, T)))
        else:
            fn = jax.jit(jax.vmap(planner.step))
        if planners is not None:
            planners[method, tkey] = planner, fn
    if cfg.part is not None:
        print(f"{time.strftime('%H:%M:%S')} {method} {tkey}: {len(todo)} scenes, batch {size}",
              file=sys.stderr, flush=True)  # fmt: skip
    for b in range(0, len(todo), size):
        if watch is not None:
            watch.check()
        chunk = todo[b : b + size]
        padded = chunk + [chunk[-1]] * (size - len(chunk))
        comp = [compiled_of(it) for it in padded]
        keys = jax.numpy.stack([
            jax.random.fold_in(jax.random.PRNGKey(cfg.seed), 1000 * it["scene"] + mi)
            for it in padded])  # fmt: skip
        params = stack_params([scene_params(c) for c in comp])
        t0 = time.time()
        if cfg.world == "ideal":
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
            rngs = [np.random.default_rng([cfg.seed, it["scene"]]) for it in chunk]
            worlds = [PerturbedWorld(c, r, planner.spec.substeps, noise=cfg.pose_noise)
                      for c, r in zip(real, rngs)]  # fmt: skip
            # A planner that never reads its observation (open_loop) is not perceived:
            # its episodes are the same, at none of the rendering (Planner.observes).
            hooks = ([perception_hook(c, r, true_yaw=cfg.true_yaw) for c, r in zip(real, rngs)]
                     if cfg.perception and planner.observes else None)  # fmt: skip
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
            row = episode_row(it, method, cfg.world, log, j, c, wall)
            if cfg.steps == "auto":
                row["budget"] = budgets[it["scene"]]
            if worlds is not None:
                row.update(world_fields(worlds[k], log, j))
            yield row
        status(f"{method}")
