"""Paired comparison of methods over the same scenes, from one or more study runs.

The study's claim "RMPC is ahead of every baseline" (docs/results.md) is a paired one: each
method ran on the same scenes, so success is compared with McNemar's exact test on the
scenes that one method solved and the other did not, and each successful-recall threshold
k with the same test on the indicator "succeeded with a collision ratio <= k %".

A study may be split over runs, for example RMPC on a GPU host and the baselines on a CPU
host (``sim_eval --methods``). :func:`load_runs` pools their episodes by scene seed, and
only those of one world: the planner settings of each method are those of its own run and
are reported with it. :func:`compare_runs` is the whole comparison of
``python -m experiments.compare``, and :func:`write_comparison` writes its files.

One world. The episodes of a scene seed ran in one world when the runs agree on the world
kind, the episode budget (``steps``, and ``budget_rule`` with ``steps="auto"``), the robot
kind and what the planner observes (``perception``, ``pose_noise``, ``true_yaw``), and
(:func:`world_of`):

* ideal world (MJX, the planning model): on ``table_friction``, which is the world's too.
  The world is the scene itself, with nothing drawn: ``seed`` and the scene index enter
  only the planner keys (``fold_in(PRNGKey(seed), 1000 * scene + m)``), a planner setting
  like ``samples``, shown with the methods where the runs' seeds differ.
* perturbed world (C MuJoCo): on ``world_version``, on ``seed`` and on each shared seed's
  scene index, since the world's friction and mass, its observation noise and its
  perception draw from ``default_rng([seed, scene])``. ``table_friction`` is the
  look-ahead's only, a planner setting.

In both, one scene seed must have one template. Runs of a ``--scenes-file`` (episodes
without a scene seed) are refused: they have nothing to pair on.
"""

from __future__ import annotations

import dataclasses
import gzip
import json
import pathlib
from collections.abc import Sequence

import numpy as np

from rmpc_jax.analysis.stats import mcnemar_exact, wilcoxon_paired
from rmpc_jax.metrics import recall_at
from rmpc_jax.study.config import FLAGS, EvalConfig
from rmpc_jax.study.methods import planner_config
from rmpc_jax.study.report import plot_recall
from rmpc_jax.study.store import (
    CONFIG,
    EPISODES,
    LEGACY_BUDGET_RULE,
    LEGACY_FLAGS,
    SCENES,
    complete_lines,
    write_atomic,
)

# Keys of config.json that define the world an episode ran in and its budget (world_of):
# runs that are pooled must agree on them (the planner keys, such as samples or horizon,
# may differ).
WORLD_KEYS = ("world", "steps", "budget_rule", "robot", "perception", "pose_noise", "true_yaw",
              "world_version", "seed", "table_friction")  # fmt: skip
PAIRED_KS = (0, 5, 10)  # the successful-recall thresholds (%) of the study's goal


def read_rows(path: pathlib.Path) -> list[dict]:
    """The episode rows of an ``episodes.jsonl`` or ``episodes.jsonl.gz``, read only.

    A torn last line (a run killed while writing) is skipped; the file is not changed.
    """
    path = pathlib.Path(path)
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rb") as f:
        return [row for _, row in complete_lines(f)]


def _run_files(folder: pathlib.Path) -> tuple[dict, pathlib.Path]:
    """A run folder's config and its episodes file (``.jsonl`` or ``.jsonl.gz``)."""
    folder = pathlib.Path(folder)
    cfg_path = folder / CONFIG
    if not cfg_path.is_file():
        raise ValueError(f"runs: {folder} holds no sim_eval run (no {CONFIG})")
    try:
        config = json.loads(cfg_path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"runs: cannot read {cfg_path}: {e}") from None
    for name in (EPISODES, EPISODES + ".gz"):
        if (folder / name).is_file():
            return config, folder / name
    raise ValueError(f"runs: {folder} has no {EPISODES} (or {EPISODES}.gz)")


def planner_settings(method: str, config: dict) -> dict:
    """The planner settings that ``method`` ran with in a run of ``config.json`` ``config``.

    Those of :func:`rmpc_jax.study.methods.planner_config` (only the flags that the method
    uses), plus the run's look-ahead backend and table friction; a config written before a
    flag existed takes that flag's meaning then (:data:`rmpc_jax.study.store.LEGACY_FLAGS`).
    """
    names = set(FLAGS) - {"out", "resume", "part", "quick"}
    flags = {k: v for k, v in {**LEGACY_FLAGS, **config}.items() if k in names}
    flags["methods"] = (method,)
    try:
        cfg = EvalConfig.from_flags(**flags)
    except (TypeError, ValueError) as e:
        raise ValueError(f"runs: cannot read the planner settings of {method!r}: {e}") from None
    settings = {k: v for k, v in planner_config(method, cfg).items() if k != "backend"}
    return {**settings, "backend": cfg.planner.backend, "table_friction": cfg.world.table_friction}


def world_of(config: dict) -> dict:
    """The world of a run of ``config.json`` ``config``: its :data:`WORLD_KEYS`.

    A key that does not make the run's world is None (module docstring, "One world"):
    ``world_version`` and ``seed`` outside the perturbed world, ``table_friction`` outside
    the ideal world, ``budget_rule`` without ``steps="auto"``. A config written before a
    key existed takes that key's meaning then (:data:`rmpc_jax.study.store.LEGACY_FLAGS`,
    :data:`~rmpc_jax.study.store.LEGACY_BUDGET_RULE`).
    """
    world = {k: config.get(k, LEGACY_FLAGS.get(k)) for k in WORLD_KEYS}
    perturbed = world["world"] == "perturbed"
    for k, applies in (("world_version", perturbed), ("seed", perturbed),
                       ("table_friction", world["world"] == "ideal")):  # fmt: skip
        world[k] = world[k] if applies else None
    auto = world["steps"] == "auto"
    world["budget_rule"] = config.get("budget_rule", LEGACY_BUDGET_RULE) if auto else None
    return world


def load_runs(folders: Sequence[pathlib.Path],
              labels: Sequence[str | None] | None = None) -> tuple[list[dict], dict]:  # fmt: skip
    """Pool the episodes of one or more runs over the same world.

    Args:
      folders: run folders of ``experiments.sim_eval`` (each with ``config.json`` and
        ``episodes.jsonl`` or ``episodes.jsonl.gz``).
      labels: one per folder, or None: a run with label ``L`` names its methods ``m[L]``,
        so that two runs of one method (say two reward weights) can be compared.

    Returns:
      ``(rows, methods)``: every episode row, and for each method the run it came from and
      that run's planner settings (:func:`planner_settings`; and its ``seed`` where the
      runs' seeds differ).

    Raises:
      ValueError: no folder; a folder that holds no run; runs of two worlds (module
        docstring, "One world"): a key of :func:`world_of` that differs, or in the
        perturbed world a seed at two scene indices, named with both runs; episodes
        without a scene seed (a ``--scenes-file`` run); a method found in two runs; or one
        seed with two scene templates.
    """
    if not folders:
        raise ValueError("runs: give at least one run folder")
    labels = [None] * len(folders) if labels is None else list(labels)
    if len(labels) != len(folders):
        raise ValueError(f"labels: {len(labels)} for {len(folders)} runs")
    runs = [(folder, label, *_run_files(folder)) for folder, label in zip(folders, labels)]
    first, first_world = runs[0][0], world_of(runs[0][2])
    for folder, _, config, _ in runs[1:]:
        world = world_of(config)
        diff = [k for k in WORLD_KEYS if world[k] != first_world[k]]
        if diff:
            shown = ", ".join(f"{k} {first_world[k]!r} against {world[k]!r}" for k in diff)
            raise ValueError(f"runs: {first} and {folder} ran in two worlds (rmpc_jax.analysis.compare, "
                             f"\"One world\"): they differ in {shown}")  # fmt: skip
    seeds = {config.get("seed") for _, _, config, _ in runs}
    rows, methods = [], {}
    index: dict[int, tuple[int, pathlib.Path]] = {}  # seed -> (scene index, run)
    for folder, label, config, path in runs:
        run_rows = read_rows(path)
        if any(r.get("seed") is None for r in run_rows):
            raise ValueError(f"runs: {folder} has episodes without a scene seed (a --scenes-file "
                             "run): compare pairs episodes by scene seed")  # fmt: skip
        if first_world["world"] == "perturbed":
            for r in run_rows:
                i, where = index.setdefault(r["seed"], (r["scene"], folder))
                if i != r["scene"]:
                    raise ValueError(
                        f"runs: {where} and {folder} ran seed {r['seed']} as scene {i} and "
                        f"{r['scene']}: the perturbed world draws from default_rng([seed, scene]), "
                        "so the two episodes ran in different worlds")  # fmt: skip
        for base in sorted({r["method"] for r in run_rows}):
            m = base if label is None else f"{base}[{label}]"
            if m in methods:
                raise ValueError(f"runs: method {m!r} is in both {methods[m]['run']} and {folder}")
            methods[m] = {"run": str(folder), **planner_settings(base, config)}
            if len(seeds) > 1:
                methods[m]["seed"] = config.get("seed")
        if label is not None:
            run_rows = [{**r, "method": f"{r['method']}[{label}]"} for r in run_rows]
        rows.extend(run_rows)
    templates: dict[int, str] = {}
    for r in rows:
        if templates.setdefault(r["seed"], r["template"]) != r["template"]:
            raise ValueError(f"runs: seed {r['seed']} has two templates, "
                             f"{templates[r['seed']]!r} and {r['template']!r}")  # fmt: skip
    return rows, methods


def paired(rows: Sequence[dict], reference: str = "rmpc", ks: Sequence[float] = PAIRED_KS) -> dict:
    """Each method against ``reference`` on the scenes that both ran.

    Args:
      rows: episode rows (``seed``, ``method``, ``success``, ``collision_ratio``).
      reference: the method every other one is compared with.
      ks: successful-recall thresholds in percent.

    Returns:
      ``{"reference": ..., "methods": {m: {...}}}``. Each entry holds ``scenes`` (the
      number of shared scenes), ``success`` and ``success_ref`` (counts), ``only_ref`` and
      ``only_method`` (discordant scenes), ``p`` (:func:`~rmpc_jax.analysis.stats.mcnemar_exact`), the mean collision
      ratios with ``p_collision`` (:func:`~rmpc_jax.analysis.stats.wilcoxon_paired` on the per-scene ratios), per
      k ``recall@k`` / ``recall_ref@k`` (successful recall on the shared scenes) with
      ``p@k``, McNemar on "succeeded with collision ratio <= k %", and on the scenes that
      both solve (``both_solved`` of them) the mean collision ratios ``collision_both`` /
      ``collision_both_ref`` (NaN when there is none) and the episodes with a collision
      ``collided_both`` / ``collided_both_ref`` and the mean control steps to success
      ``steps_both`` / ``steps_both_ref``; ``wall`` / ``wall_ref``, the mean wall time
      per episode on the shared scenes (s; NaN where rows carry no ``wall_s``).

    Raises:
      ValueError: ``reference`` has no episode, or a method has two rows for one seed.
    """
    by: dict[str, dict[int, dict]] = {}
    for r in rows:
        seen = by.setdefault(r["method"], {})
        if r["seed"] in seen:
            raise ValueError(f"rows: method {r['method']!r} has two episodes of seed {r['seed']}")
        seen[r["seed"]] = r
    if reference not in by:
        raise ValueError(f"reference: no episode of {reference!r}; methods: {', '.join(sorted(by))}")
    ref = by[reference]
    out = {"reference": reference, "ks": list(ks), "methods": {}}
    for m in sorted(by, key=lambda m: (m != reference, m)):
        seeds = sorted(set(ref) & set(by[m]))
        a = [ref[s] for s in seeds]
        b = [by[m][s] for s in seeds]
        ok_a = np.array([bool(r["success"]) for r in a], bool)
        ok_b = np.array([bool(r["success"]) for r in b], bool)
        ca = np.array([r["collision_ratio"] for r in a], float)
        cb = np.array([r["collision_ratio"] for r in b], float)
        e = {"scenes": len(seeds), "success": int(ok_b.sum()), "success_ref": int(ok_a.sum()),
             "collision_mean": float(cb.mean()) if seeds else float("nan"),
             "collision_mean_ref": float(ca.mean()) if seeds else float("nan")}  # fmt: skip
        e["only_ref"], e["only_method"] = int(np.sum(ok_a & ~ok_b)), int(np.sum(ok_b & ~ok_a))
        e["p"] = mcnemar_exact(e["only_ref"], e["only_method"])
        e["p_collision"] = wilcoxon_paired(ca, cb)
        both = ok_a & ok_b
        e["both_solved"] = int(both.sum())
        e["collision_both"] = float(cb[both].mean()) if both.any() else float("nan")
        e["collision_both_ref"] = float(ca[both].mean()) if both.any() else float("nan")
        e["collided_both"] = int(np.sum(cb[both] > 0))
        e["collided_both_ref"] = int(np.sum(ca[both] > 0))
        e["wall"], e["wall_ref"] = _mean_wall(b), _mean_wall(a)
        e["steps_both"] = _mean_steps([r for r, ok in zip(b, both) if ok])
        e["steps_both_ref"] = _mean_steps([r for r, ok in zip(a, both) if ok])
        ra, rb = recall_at(ca, ks, ok_a), recall_at(cb, ks, ok_b)
        for k in ks:
            tag = f"recall@{k:g}"
            hit_a = ok_a & (ca <= k / 100 + 1e-9)
            hit_b = ok_b & (cb <= k / 100 + 1e-9)
            e[tag], e[f"recall_ref@{k:g}"] = rb[tag], ra[tag]
            e[f"p@{k:g}"] = mcnemar_exact(int(np.sum(hit_a & ~hit_b)), int(np.sum(hit_b & ~hit_a)))
        out["methods"][m] = e
    return out


def _mean_steps(rows: Sequence[dict]) -> float:
    """Mean ``steps`` (control steps to success, for solved rows); NaN with none or a row without."""
    steps = [r.get("steps") for r in rows]
    return float(np.mean(steps)) if steps and None not in steps else float("nan")


def _mean_wall(rows: Sequence[dict]) -> float:
    """Mean ``wall_s`` of episode rows; NaN when there is none or a row has none."""
    walls = [r.get("wall_s") for r in rows]
    return float(np.mean(walls)) if walls and None not in walls else float("nan")


def ahead_of_all(result: dict, alpha: float = 0.01) -> dict[str, bool]:
    """Whether the reference is ahead of every other method.

    Returns:
      ``{"success": ..., "recall@k": ..., "collision": ..., "collision_both": ...}``: on
      success, more successes than each method with McNemar ``p < alpha``; on each
      successful recall likewise, a higher recall with ``p@k < alpha`` (the study's goal);
      on collision, a lower mean collision ratio than each method; on ``collision_both``, a
      mean collision ratio at most each method's on the scenes that both solve (False where
      they solve none together). All False when there is no other method.
    """
    others = [e for m, e in result["methods"].items() if m != result["reference"]]
    verdict = {"success": bool(others) and all(
        e["success_ref"] > e["success"] and e["p"] < alpha for e in others)}  # fmt: skip
    for k in result["ks"]:
        tag = f"recall@{k:g}"
        verdict[tag] = bool(others) and all(
            e[f"recall_ref@{k:g}"] > e[tag] and e[f"p@{k:g}"] < alpha for e in others)
    verdict["collision"] = bool(others) and all(
        e["collision_mean_ref"] < e["collision_mean"] for e in others)
    verdict["collision_both"] = bool(others) and all(
        e["both_solved"] > 0 and e["collision_both_ref"] <= e["collision_both"] for e in others)
    return verdict


def format_paired(result: dict, methods: dict | None = None) -> str:
    """A Markdown table of :func:`paired`'s result (and each method's planner settings)."""
    ks = result["ks"]
    ref = result["reference"]
    head = ["method", "scenes", "success", "mean collision ratio",
            "successful recall@" + "/".join(f"{k:g}" for k in ks),
            f"{ref} only / method only", "McNemar p (success)", "Wilcoxon p (collision ratio)",
            "McNemar p (recall@" + "/".join(f"{k:g}" for k in ks) + ")",
            f"on the scenes both solve: collision ratio {ref} / method (episodes with one)",
            "mean time per episode"]  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for m, e in result["methods"].items():
        n = e["scenes"]
        rate = f"{e['success']}/{n} = {e['success'] / n:.1%}" if n else "0/0"
        rec = "/".join(f"{e[f'recall@{k:g}']:.2f}" for k in ks)
        if m == ref:
            cells = [f"**{m}**", str(n), rate, f"{e['collision_mean']:.2%}", rec, "—", "—", "—", "—", "—",
                     _seconds(e["wall"])]  # fmt: skip
        else:
            pk = "/".join(f"{e[f'p@{k:g}']:.2g}" for k in ks)
            both = (f"{e['both_solved']} scenes: {e['collision_both_ref']:.3%} ({e['collided_both_ref']}) / "
                    f"{e['collision_both']:.3%} ({e['collided_both']})" if e["both_solved"] else "none")
            cells = [m, str(n), rate, f"{e['collision_mean']:.2%}", rec,
                     f"{e['only_ref']} / {e['only_method']}", f"{e['p']:.2g}",
                     f"{e['p_collision']:.2g}", pk, both, _seconds(e["wall"])]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    if methods:
        lines.append("")
        for m in result["methods"]:
            s = methods[m]
            shown = ", ".join(f"{k} {v}" for k, v in s.items() if k != "run" and v is not None)
            lines.append(f"* {m}: {s['run']} ({shown})")
    return "\n".join(lines)


def _seconds(t: float) -> str:
    return "—" if np.isnan(t) else f"{t:.1f} s"


def parse_runs(runs: Sequence[str]) -> tuple[list[pathlib.Path], list[str | None]]:
    """The folders and labels of run arguments, each ``DIR`` or ``LABEL=DIR``.

    A label holds no ``/``, so that a folder whose path holds ``=`` stays a folder.
    """
    folders, labels = [], []
    for spec in runs:
        label, sep, folder = spec.partition("=")
        if sep and label and "/" not in label:
            labels.append(label)
            folders.append(pathlib.Path(folder))
        else:
            labels.append(None)
            folders.append(pathlib.Path(spec))
    return folders, labels


@dataclasses.dataclass(frozen=True)
class Comparison:
    """Pooled runs, each method paired with the reference (:func:`compare_runs`).

    Attributes:
      runs: the run arguments, each ``DIR`` or ``LABEL=DIR``.
      rows: every pooled episode row.
      methods: each method's run and planner settings (:func:`load_runs`).
      result: :func:`paired`'s result.
      alpha: the McNemar level of ``verdict``.
      verdict: :func:`ahead_of_all`.
      text: the Markdown table and the verdict line, as the command prints them.
      strata: with ``by_stratum``, :func:`paired`'s result within each stratum of
        :func:`strata_of` that holds episodes (``{"obstacle": ..., "clear": ...}``), else {}.
    """

    runs: tuple[str, ...]
    rows: list[dict]
    methods: dict
    result: dict
    alpha: float
    verdict: dict[str, bool]
    text: str
    strata: dict = dataclasses.field(default_factory=dict)


def compare_runs(runs: Sequence[str], reference: str = "rmpc", alpha: float = 0.01,
                 by_stratum: bool = False) -> Comparison:  # fmt: skip
    """Pool runs (:func:`parse_runs`, :func:`load_runs`) and compare each method with ``reference``.

    With ``by_stratum`` the comparison is made within each stratum of the scenes too
    (:func:`strata_of`), each its own table.

    Raises:
      ValueError: as :func:`load_runs`, :func:`paired` and :func:`strata_of`.
    """
    folders, labels = parse_runs(runs)
    rows, methods = load_runs(folders, labels)
    result = paired(rows, reference)
    verdict = ahead_of_all(result, alpha)
    text = format_paired(result, methods) + "\n\n" + (
        f"{reference} ahead of every other method: "
        + ", ".join(f"{k} {'yes' if v else 'no'}" for k, v in verdict.items())
        + f" (success and recall: McNemar p < {alpha:g}; collision_both: on the scenes both solve)"
    )
    strata = {}
    if by_stratum:
        of = strata_of(folders)
        for name in STRATA:
            part = [r for r in rows if of[r["seed"]] == name]
            if any(r["method"] == reference for r in part):
                strata[name] = paired(part, reference)
                text += f"\n\nStratum {name!r} ({STRATA_NOTE[name]}):\n\n" + format_paired(strata[name])
    return Comparison(tuple(runs), rows, methods, result, alpha, verdict, text, strata)


# The strata of strata_of, and what each holds.
STRATA = ("obstacle", "clear")
STRATA_NOTE = {"obstacle": "an obstacle overlaps the target's straight sweep to the goal",
               "clear": "the straight push is clear"}  # fmt: skip


def strata_of(folders: Sequence[pathlib.Path]) -> dict[int, str]:
    """Each scene seed's stratum, ``"obstacle"`` or ``"clear"``, from the runs' ``scenes.json``.

    A scene is of the obstacle stratum where an obstacle overlaps the target's straight
    sweep to the goal (:func:`rmpc_jax.scene.geometry.straight_push_blocked`), at its start.

    Raises:
      ValueError: a run without ``scenes.json`` (written by every run since 2026-12-13), or
        one whose episodes name a scene it does not hold.
    """
    from rmpc_jax.scene import Scene
    from rmpc_jax.scene.geometry import straight_push_blocked

    out: dict[int, str] = {}
    for folder in folders:
        path = pathlib.Path(folder) / SCENES
        if not path.exists():
            raise ValueError(f"--strata: {folder} has no {SCENES} to tell the scenes' strata from")
        scenes = json.loads(path.read_text())
        for r in read_rows(_run_files(folder)[1]):
            if r["seed"] in out:
                continue
            if not 0 <= r["scene"] < len(scenes):
                raise ValueError(f"--strata: {path} holds no scene {r['scene']}")
            blocked = straight_push_blocked(Scene.from_dict(scenes[r["scene"]]))
            out[r["seed"]] = STRATA[0] if blocked else STRATA[1]
    return out


def write_comparison(out: pathlib.Path, comparison: Comparison) -> None:
    """Write ``compare.json``, ``compare.md`` and the recall figures of the pooled episodes."""
    c = comparison
    out.mkdir(parents=True, exist_ok=True)
    doc = {**c.result, "ahead": c.verdict, "alpha": c.alpha, "planners": c.methods,
           "runs": list(c.runs)}  # fmt: skip
    if c.strata:
        doc["strata"] = c.strata
    write_atomic(out / "compare.json", json.dumps(doc, indent=2))
    write_atomic(out / "compare.md", c.text + "\n")
    plot_recall(out, c.rows, list(c.result["methods"]))
