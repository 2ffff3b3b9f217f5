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
(:func:`rmpc_jax.study.units.unit_episodes`). ``--cluster ray`` runs chunks of a unit's
scenes, whole batches of it, as Ray tasks (:mod:`rmpc_jax.study.cluster`).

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

Budgets. With ``steps="auto"`` each scene gets its own T
(:func:`rmpc_jax.study.units.scene_budget`). A unit runs the longest of its scenes' budgets
and cuts every episode at its own (:func:`rmpc_jax.loop.cut_episode`): a closed-loop
episode does not depend on its budget before the budget ends it, except ``open_loop``,
which plans over the unit's T.
"""

from __future__ import annotations

import contextlib
import json
import pathlib
import sys
from collections.abc import Sequence

from rmpc_jax.planners import METHODS
from rmpc_jax.study import batching, budget, provenance, report, runner, store
from rmpc_jax.study.config import ConfigError, EvalConfig
from rmpc_jax.study.methods import check_planner_keys, resolve_backend
from rmpc_jax.study.scenes import check_budgets, load_scenes
from rmpc_jax.study.units import model_dofs, unit_batch, unit_episodes, unit_steps

# ----------------------------------------------------------------------------- run


def run_study(cfg: EvalConfig, items: list[dict] | None = None, command: Sequence[str] | None = None,
              progress: bool = True) -> dict | None:  # fmt: skip
    """Run the study of ``cfg``, writing results as they come.

    Args:
      cfg: the study.
      items: its scenes (default :func:`load_scenes`).
      command: the command line that runs this study (``cfg.run.workers > 1`` starts copies).
      progress: show a progress bar.

    Returns:
      The summary (:func:`rmpc_jax.study.report.write_summary`); None in a worker (``part``).

    Raises:
      ConfigError: another driver holds the folder (:func:`rmpc_jax.study.store.run_lock`);
        a new run's folder already holds a run; a resumed one's flags, scenes or units'
        (T, batch) differ from its folder's (:func:`check_units`), or its recorded code
        differs from this code (without ``cfg.run.allow_code_change``;
        :mod:`rmpc_jax.study.provenance`). Each before anything is written.
    """
    if cfg.run.cluster == "ray":  # join or start Ray: the tasks' GPU share settles --backend auto
        from rmpc_jax.study import cluster

        cfg = cluster.connect(cfg)
    say = (lambda text: print(f"sim_eval: {text}", flush=True)) if progress else None
    backend = resolve_backend(cfg.planner.backend, cfg.run.batch, cfg.run.devices, say)
    cfg = cfg.replace(backend=backend)  # saved resolved
    if items is None:
        items = load_scenes(cfg)  # bad input fails before any write
    else:
        check_budgets(cfg, items)
    if cfg.run.part is not None:  # a --workers part: its parent holds the folder and wrote it
        return _run(cfg, cfg.run.folder(), items, progress)
    if cfg.run.resume is None and cfg.run.out is None:  # results/<timestamp>, a folder of its own
        cfg = cfg.replace(out=store.new_folder(cfg.run.folder()))
    out = cfg.run.folder()
    try:  # before the lock, which leaves its file in the folder: a refused run touches nothing
        if cfg.run.resume is None:
            store.check_new_folder(out)
        else:
            store.read_config(out)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    with contextlib.ExitStack() as held:
        try:
            held.enter_context(store.run_lock(out, command))  # one driver per folder
        except store.LockError as e:
            raise ConfigError(str(e)) from None
        _prepare(cfg, out, items)
        return _run(cfg, out, items, progress, command)


def _prepare(cfg: EvalConfig, out: pathlib.Path, items: list[dict]) -> None:
    """Check a new or resumed run against its folder, then write ``config.json`` and ``scenes.json``.

    Raises:
      ConfigError: see :func:`run_study`.
    """
    code, saved_scenes = provenance.code_version(), []
    saved, done, history, warning = None, 0, [], None
    try:
        if cfg.run.resume is None:
            store.check_new_folder(out)
        else:
            saved = store.read_config(out)
            store.check_resume(saved, cfg.to_json(), out)
            episodes = store.EpisodeStore(out / store.EPISODES)  # reads only
            done = len(episodes.done)
            history, warning = provenance.check_code(saved, code, out, done, cfg.run.allow_code_change)
            saved_scenes = store.check_scenes(out, items)
            check_units(cfg, saved, items, saved_scenes, episodes.rows, out)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    if saved is not None:
        check_planner_keys(saved, out)
    if warning:
        print(f"sim_eval: warning: {warning}", file=sys.stderr)
    store.write_config(out, {**cfg.to_json(), "code": code, "code_history": history,
                             "hosts": provenance.hosts_after(saved, done)})  # fmt: skip
    scenes = [it["obj"].to_dict() for it in items]
    if len(saved_scenes) > len(scenes):  # a resumed run of fewer scenes keeps the list whole
        scenes = saved_scenes
    store.write_atomic(out / store.SCENES, json.dumps(scenes))


def check_units(cfg: EvalConfig, saved: dict, items: list[dict], saved_scenes: list[dict],
                rows: list[dict], out: pathlib.Path) -> None:  # fmt: skip
    """Refuse a resumed run whose units would run another T or batch size than their rows did.

    A unit's T and batch size follow from its whole group of scenes and from ``--batch``
    and ``--devices`` (:mod:`rmpc_jax.study.units`), and ``open_loop`` plans over T, so a
    resumed run of more or fewer scenes, or of another batch, could make a unit's later
    episodes otherwise than its earlier ones. Rows record their unit's ``T`` and ``batch``;
    for rows written before they did, the run's scene count, ``--batch`` and
    ``--devices`` must be the saved ones.

    Raises:
      ValueError: naming the unit, both values and what to do.
    """
    from rmpc_jax.scene import Scene

    template_of = {i: Scene.from_dict(d).template_key() for i, d in enumerate(saved_scenes)}
    groups: dict = {}
    for it in items:
        template_of[it["scene"]] = it["obj"].template_key()
        groups.setdefault(it["obj"].template_key(), []).append(it)
    made: dict = {}
    for r in rows:
        made.setdefault((r["method"], template_of.get(r["scene"])), set()).add(
            (r.get("T"), r.get("batch")))
    config = pathlib.Path(out) / store.CONFIG
    if any(None in pair for pairs in made.values() for pair in pairs):
        changed = [k for k in ("scenes", "batch", "devices") if saved.get(k) != cfg.to_json()[k]]
        if changed:
            raise ValueError(
                f"--resume: {config}'s rows record no T or batch size (written by older code), "
                "so this run cannot show that its episodes would be made as theirs were: "
                + "; ".join(f"--{k} was {saved.get(k)!r}, now {cfg.to_json()[k]!r}" for k in changed)
                + " (repeat them, or write to a new --out)"
            )  # fmt: skip
        return
    devices = None if cfg.run.cluster == "ray" else batching.select_devices(cfg.run.devices)
    for method in cfg.planner.methods:
        for tkey, group in groups.items():
            if (method, tkey) not in made:
                continue
            if devices is None:
                from rmpc_jax.study.cluster import chunk_batch_size

                size = chunk_batch_size(cfg, method, group)
            else:
                size = unit_batch(cfg, method, group, model_dofs(cfg, group[0]), devices)
            now = (unit_steps(cfg, group), size)
            was = sorted(made[method, tkey])
            if was != [now]:
                raise ValueError(
                    f"--resume: the unit {method} / {'/'.join([tkey[0], *tkey[1]])} of {config} "
                    f"ran its rows at (T, batch) {', '.join(map(str, was))}; this run would run "
                    f"it at {now} (a unit's T and batch follow from its whole group of scenes, "
                    "--batch and --devices): repeat the saved --scenes, --batch and --devices, "
                    "or write to a new --out"
                )  # fmt: skip


def _run(cfg: EvalConfig, out: pathlib.Path, items: list[dict], progress: bool,
         command: Sequence[str] | None = None) -> dict | None:  # fmt: skip
    """Run the episodes of ``cfg`` not yet in ``out`` and write the summary (:func:`run_study`)."""
    scenes = {it["scene"]: it["obj"] for it in items}
    episodes = store.EpisodeStore(out / store.EPISODES)
    groups: dict = {}
    for it in items:
        groups.setdefault(it["obj"].template_key(), []).append(it)
    units = [(m, t, len(g)) for m in cfg.planner.methods for t, g in groups.items()]
    wanted = {(it["scene"], m) for it in items for m in cfg.planner.methods}
    total, initial = len(wanted), len(episodes.done & wanted)
    if cfg.run.part is None:
        note = (" (quick default: first held-out scenes of one template; --scenes 500 for the study)"
                if cfg.world.quick else "")  # fmt: skip
        p = cfg.planner
        print(f"sim_eval: {len(items)} scenes in {len(groups)} template(s) x {len(p.methods)} "
              f"methods, world={cfg.world.world}, K={p.samples}, H={p.horizon}, T={cfg.world.steps}{note}",
              file=sys.stderr)  # fmt: skip
    if cfg.run.cluster == "ray":
        from rmpc_jax.study import cluster

        cluster.run_chunks(cfg, out, groups, episodes, wanted, progress=progress)
    elif cfg.run.workers > 1:
        if command is None:
            raise ValueError("command: workers > 1 needs the study's command line to start them")
        print(f"sim_eval: writing to {out}; {cfg.run.workers} worker processes", file=sys.stderr)
        runner.run_workers(command, cfg.run.workers, out, wanted)
        episodes.refresh()
    else:
        if cfg.run.part is not None:
            # Shared by what was left when the workers started: the file's first N rows
            # (runner.worker_command), the same for every worker.
            head = episodes.rows[: cfg.run.part[2]] if len(cfg.run.part) == 3 else []
            scene_ids = {t: [it["scene"] for it in g] for t, g in groups.items()}
            left = runner.units_left(units, scene_ids, {store.episode_key(r) for r in head})
            owner = runner.assign_units(left, cfg.run.part[1])
            units = [u for u, o in zip(units, owner) if o == cfg.run.part[0]]
        evaluate_units(cfg, out, units, groups, episodes, total, initial,
                       progress=progress and cfg.run.part is None)  # fmt: skip
    if cfg.run.part is not None:
        return None
    rows = [r for r in episodes.rows if r["scene"] in scenes]
    rows.sort(key=lambda r: r["scene"])  # the file's order is the schedule's: sum in scene order
    found = {r["method"] for r in rows}  # this run's methods first, then earlier runs' ones
    methods = (*cfg.planner.methods, *(m for m in METHODS if m in found and m not in cfg.planner.methods))
    summary = report.write_summary(out, rows, methods)
    report.plot_recall(out, rows, methods)
    report.plot_trajectories(out, rows, scenes, methods)
    longest = (max(int(r["budget"]) for r in rows) if cfg.world.steps == "auto" else cfg.world.steps)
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

    devices = batching.select_devices(cfg.run.devices)
    watch = runner.ParentWatch() if cfg.run.part is not None else None
    if cfg.run.part is None:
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
