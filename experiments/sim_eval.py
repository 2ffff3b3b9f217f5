"""The simulation study (paper Sec. 4.2): RMPC against its baselines on held-out scenes.

Run ``python -m experiments.sim_eval`` for the quick default (a few held-out scenes of one
template, all five methods, ~10 minutes on a 2-core CPU) or ``--scenes 500`` for the full
held-out set. Results go to ``--out`` (default ``results/<timestamp>``):

* ``episodes.jsonl``: one line per (scene, method), appended and flushed as soon as the
  episode (or its batch) ends; ``--resume DIR`` skips finished pairs and never duplicates;
* ``scenes.json``: the evaluated scenes, indexed by the ``scene`` field of each line;
* ``summary.json``, ``summary.csv``: per-method success, collision ratios, recall at k%;
* ``recall_collision.png``, ``recall_collision_success.png``, ``trajectories.png``.

Worlds: ``ideal`` steps the planning model itself in MJX (episodes batched over scenes);
``perturbed`` is C MuJoCo with free 3D objects and +-30% friction and mass, observed
through rendered point clouds and recomposition (``--no-perception``: true poses plus noise).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import datetime
import fcntl
import json
import math
import os
import pathlib
import subprocess
import sys
import time

import numpy as np

METHODS = ("rmpc", "rmp", "mpc", "open_loop", "direct")
DEFAULT_SCENES = 3  # quick default, one template: see --single-template
FULL_K, FULL_H = 32, 15  # the study's defaults
QUICK_K, QUICK_H = 16, 12  # the quick run's, so that it fits ~10 minutes on 2 CPU cores


def parse_args(argv=None) -> argparse.Namespace:
    """Command-line arguments."""
    p = argparse.ArgumentParser(prog="python -m experiments.sim_eval", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenes", type=int, default=None,
                   help=f"number of held-out scenes (default {DEFAULT_SCENES}, quick run; 500 = full set)")
    p.add_argument("--scenes-file", type=pathlib.Path, default=None,
                   help="JSON list of version-1 scenes instead of random held-out scenes")
    p.add_argument("--methods", default=",".join(METHODS), help="comma-separated subset of " + ",".join(METHODS))
    p.add_argument("--seed", type=int, default=0, help="planner PRNG seed")
    p.add_argument("--num-objects", type=int, default=3, help="objects per random scene, target included")
    p.add_argument("--robot", default="pusher", help="robot kind of random scenes (rmpc_jax.robots.ROBOTS)")
    p.add_argument("--pose-approach", action="store_true",
                   help="rccar: approach the target along Reeds-Shepp paths to the pre-push pose "
                        "(rmp, rmpc; docs/rccar.md) instead of the point attractor")
    p.add_argument("--shaping", type=float, default=0.0,
                   help="rmpc: scale of the potential-based reward shaping toward the pre-push pose "
                        "(rmpc_jax/planners/rmpc.py; 0, the default, is the paper's reward)")
    p.add_argument("--samples", type=int, default=None,
                   help=f"K, samples per planning step (rmpc, mpc); default {FULL_K} ({QUICK_K} in the quick run)")
    p.add_argument("--horizon", type=int, default=None,
                   help=f"H, look-ahead control steps (rmpc, mpc); default {FULL_H} ({QUICK_H} in the quick run)")
    p.add_argument("--steps", type=int, default=80, help="T, control steps per episode (0.1 s each)")
    p.add_argument("--world", choices=("ideal", "perturbed"), default="ideal")
    p.add_argument("--perception", action=argparse.BooleanOptionalAction, default=None,
                   help="perturbed world: rebuild the planner's scene from rendered, recomposed "
                        "point clouds (default on there; --no-perception: true poses plus "
                        "5 mm / 2 deg noise)")
    p.add_argument("--batch", type=int, default=1,
                   help="scenes per batched episode call (0 = all scenes of a template at once)")
    p.add_argument("--workers", type=int, default=1,
                   help="run the (method, template) units in this many processes at once, e.g. "
                        "to overlap compilation on a many-core GPU host; they append to one "
                        "episodes.jsonl under a file lock")
    p.add_argument("--part", default=None, help=argparse.SUPPRESS)  # "I/P": one of --workers' processes
    p.add_argument("--devices", type=int, default=None,
                   help="shard each batch of scenes over this many local devices (default 1; "
                        "0 = all); the batch is rounded up to a multiple of it")
    p.add_argument("--single-template", action=argparse.BooleanOptionalAction, default=None,
                   help="keep only held-out scenes of the first scene's template "
                        "(default: on for the quick run, off with --scenes/--scenes-file)")
    p.add_argument("--prune-pairs", action="store_true",
                   help="plan without obstacle-obstacle contact pairs (compile_scene("
                        "prune_obstacle_pairs=True): ~1.5x faster look-aheads on CPU); the worlds keep them")
    p.add_argument("--out", type=pathlib.Path, default=None, help="output folder (default results/<timestamp>)")
    p.add_argument("--resume", type=pathlib.Path, default=None, help="continue the run in this folder")
    args = p.parse_args(argv)
    saved = None
    if args.resume is not None:
        if not (args.resume / "config.json").is_file():
            p.error(f"--resume: {args.resume} holds no sim_eval run (no config.json)")
        # Resuming restores the run's own flags; flags given again must agree (check_resume).
        saved = read_config(args.resume)
        p.set_defaults(**saved_flags(saved))
        args = p.parse_args(argv)
    methods = tuple(m for m in args.methods.split(",") if m)
    bad = [m for m in methods if m not in METHODS]
    if bad:
        p.error(f"--methods: unknown {bad[0]!r}; known: {', '.join(METHODS)}")
    args.methods = methods
    quick = args.scenes is None and args.scenes_file is None
    if args.samples is None:
        args.samples = QUICK_K if quick else FULL_K
    if args.horizon is None:
        args.horizon = QUICK_H if quick else FULL_H
    for name in ("samples", "horizon", "steps", "workers", "num_objects"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')}: must be >= 1")
    if args.batch < 0:
        p.error("--batch: must be >= 0")
    if not args.shaping >= 0.0:
        p.error("--shaping: must be >= 0")
    if args.pose_approach and args.scenes_file is None and args.robot != "rccar":
        p.error("--pose-approach: only for --robot rccar")
    if args.part is not None:
        try:
            i, n = (int(x) for x in args.part.split("/"))
            assert 0 <= i < n
        except (ValueError, AssertionError):
            p.error(f"--part: expected I/P with 0 <= I < P, got {args.part!r}")
        args.part = (i, n)
    if args.scenes is not None and args.scenes < 1:
        p.error("--scenes: must be >= 1")
    from rmpc_jax.robots import ROBOTS

    if args.robot not in ROBOTS:
        p.error(f"--robot: unknown {args.robot!r}; known: {', '.join(ROBOTS)}")
    if args.perception and args.world != "perturbed":
        p.error("--perception needs --world perturbed")
    if args.perception is None:
        args.perception = args.world == "perturbed"
    if args.devices is not None and args.devices < 0:
        p.error("--devices: must be >= 0")
    if args.single_template is None:
        args.single_template = quick
    args.quick = quick
    if saved is not None:
        check_resume(saved, args)
    return args


# ----------------------------------------------------------------------------- scenes


def load_scenes(args) -> list[dict]:
    """The evaluation scenes as ``{"scene": i, "seed": s or None, "obj": Scene}``."""
    from rmpc_jax.scene import HELDOUT_SEED_START, HELDOUT_SEEDS, Scene, random_scene

    if args.scenes_file is not None:
        try:
            raw = json.loads(args.scenes_file.read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise SystemExit(f"--scenes-file: cannot read {args.scenes_file}: {e}") from None
        if not isinstance(raw, list):
            raise SystemExit("--scenes-file: expected a JSON list of scenes")
        items = []
        for i, r in enumerate(raw):
            try:
                items.append({"scene": i, "seed": None, "obj": Scene.from_dict(r)})
            except ValueError as e:
                raise SystemExit(f"--scenes-file: scenes[{i}]: {e}") from None
        return items[: args.scenes] if args.scenes else items
    n = args.scenes or DEFAULT_SCENES
    items, seed = [], HELDOUT_SEED_START
    first_template = None
    while len(items) < n:
        if seed >= HELDOUT_SEEDS.stop:
            raise SystemExit(f"--scenes: only {len(items)} held-out scenes (of {len(HELDOUT_SEEDS)})"
                             + (" match the first template" if args.single_template else ""))
        s = random_scene(seed, num_objects=args.num_objects, robot=args.robot)
        key = s.template_key()
        first_template = first_template or key
        if not args.single_template or key == first_template:
            items.append({"scene": len(items), "seed": seed, "obj": s})
        seed += 1
    return items


# ----------------------------------------------------------------------------- results


@contextlib.contextmanager
def _locked(path: pathlib.Path):
    """Hold an exclusive lock beside ``path`` (``--workers`` processes share one file)."""
    with open(path.with_name("." + path.name + ".lock"), "w") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def read_done(path: pathlib.Path) -> tuple[list[dict], set]:
    """Rows already in ``episodes.jsonl`` and their (scene, method) keys.

    A torn last line (an interrupted write) is dropped and cut from the file so that the
    next append starts on a clean line.
    """
    if not path.exists():
        return [], set()
    rows, good_bytes = [], 0
    with _locked(path):
        with open(path, "rb") as f:
            for line in f:
                try:
                    rows.append(json.loads(line))
                    good_bytes += len(line)
                except json.JSONDecodeError:
                    break
        if good_bytes != path.stat().st_size:
            with open(path, "r+b") as f:
                f.truncate(good_bytes)
    return rows, {(r["scene"], r["method"]) for r in rows}


def append_row(path: pathlib.Path, row: dict) -> None:
    """Append one JSON line and force it to disk."""
    with _locked(path), open(path, "a") as f:
        f.write(json.dumps(row) + "\n")
        f.flush()
        os.fsync(f.fileno())


def episode_row(item, method, world, log, k, compiled, wall) -> dict:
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


def write_summary(out: pathlib.Path, rows: list[dict], methods) -> dict:
    """``summary.json`` and ``summary.csv``, one entry per method."""
    from rmpc_jax.metrics import summarize_method

    summary = {m: summarize_method([r for r in rows if r["method"] == m]) for m in methods}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    cols = ["method"] + list(next(iter(summary.values())).keys())
    with open(out / "summary.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for m, s in summary.items():
            w.writerow([m] + [s[c] for c in cols[1:]])
    return summary


def format_table(summary: dict) -> str:
    """A plain-text table of the main numbers."""
    head = f"{'method':<10} {'trials':>6} {'success':>8} {'coll.mean':>9} {'coll.med':>8} " \
           f"{'final.d':>8} {'R@0':>5} {'R@10':>5} {'R@30':>5} {'NaN':>4}"
    lines = [head, "-" * len(head)]
    for m, s in summary.items():
        lines.append(
            f"{m:<10} {s['trials']:>6} {s['success_rate']:>8.2f} {s['collision_ratio_mean']:>9.3f} "
            f"{s['collision_ratio_median']:>8.3f} {s['final_distance_mean']:>8.3f} "
            f"{s['all_recall@0']:>5.2f} {s['all_recall@10']:>5.2f} {s['all_recall@30']:>5.2f} "
            f"{s['nan_count']:>4}"
        )
    return "\n".join(lines)


# ----------------------------------------------------------------------------- plots


def plot_recall(out: pathlib.Path, rows: list[dict], methods) -> None:
    """The paper's Figs. 4 and 5: recall against the collision-ratio threshold."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rmpc_jax.metrics import recall_at

    ks = np.linspace(0, 100, 101)
    for name, only_success, title in (
        ("recall_collision.png", False, "all trials"),
        ("recall_collision_success.png", True, "successful trials"),
    ):
        fig, ax = plt.subplots(figsize=(4.5, 3.4), dpi=100)
        for m in methods:
            r = [x for x in rows if x["method"] == m]
            if not r:
                continue
            rec = recall_at([x["collision_ratio"] for x in r], ks,
                            [x["success"] for x in r] if only_success else None)
            ax.plot(ks, list(rec.values()), label=m)
        ax.set_xlabel("collision ratio threshold k (%)")
        ax.set_ylabel("recall")
        ax.set_title(f"Recall at k% collision ratio ({title})", fontsize=9)
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / name)
        plt.close(fig)


def plot_trajectories(out: pathlib.Path, rows: list[dict], scenes: dict, methods, max_scenes=3):
    """Top-down plots of a few episodes (like the paper's Fig. 6)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.patches as mpatches
    import matplotlib.pyplot as plt

    ids = sorted({r["scene"] for r in rows})[:max_scenes]
    if not ids:
        return
    fig, axes = plt.subplots(len(ids), len(methods), figsize=(2.6 * len(methods), 2.4 * len(ids)),
                             dpi=90, squeeze=False)
    by = {(r["scene"], r["method"]): r for r in rows}
    for i, sid in enumerate(ids):
        scene = scenes[sid]
        for j, m in enumerate(methods):
            ax = axes[i][j]
            r = by.get((sid, m))
            for k, oi in enumerate(scene.compiled_order()):
                o = scene.objects[oi]
                fp = o.footprint
                colour = "tab:red" if k == 0 else "0.5"
                poses = [(o.x, o.y, o.yaw, "none", colour)]
                if r is not None:
                    x, y, yaw = r["objects_final"][k]
                    poses.append((x, y, yaw, colour, colour))
                for x, y, yaw, face, edge in poses:
                    if fp.kind == "disc":
                        patch = mpatches.Circle((x, y), fp.half[0], fc=face, ec=edge, alpha=0.6)
                    else:
                        hx, hy = fp.half
                        c, s = math.cos(yaw), math.sin(yaw)
                        corner = (x - c * hx + s * hy, y - s * hx - c * hy)
                        patch = mpatches.Rectangle(corner, 2 * hx, 2 * hy, angle=math.degrees(yaw),
                                                   fc=face, ec=edge, alpha=0.6)
                    ax.add_patch(patch)
            g = scene.goal
            ax.add_patch(mpatches.Circle((g.x, g.y), g.tolerance, fc="none", ec="tab:green", lw=1.5))
            if r is not None:
                rp, tp = np.array(r["robot_path"]), np.array(r["target_path"])
                ax.plot(rp[:, 0], rp[:, 1], "b-", lw=1)
                ax.plot(tp[:, 0], tp[:, 1], "r-", lw=1)
                ax.set_title(f"{m} s{sid}: {'ok' if r['success'] else 'fail'}, "
                             f"coll {r['collision_ratio']:.2f}", fontsize=7)
            ws = scene.workspace
            ax.set_xlim(*ws.x)
            ax.set_ylim(*ws.y)
            ax.set_aspect("equal")
            ax.tick_params(labelsize=5)
    fig.tight_layout()
    fig.savefig(out / "trajectories.png")
    plt.close(fig)


# ----------------------------------------------------------------------------- run


def perception_hook(compiled, rng):
    """An ``on_step`` that rebuilds the planner's view from a rendered, recomposed cloud.

    The robot's own state comes from proprioception (the world's joints); object poses come
    from :func:`rmpc_jax.perception.perceive_scene`, tracked from step to step, and object
    velocities are taken as zero (quasi-static pushing).
    """
    import jax.numpy as jnp

    from rmpc_jax.perception import Camera, perceive_scene
    from rmpc_jax.planners import Observation

    ws = compiled.scene.workspace
    cx, cy = (ws.x[0] + ws.x[1]) / 2, (ws.y[0] + ws.y[1]) / 2
    camera = Camera.look_at((cx, cy - 0.9, 1.2), (cx, cy, 0.0))
    belief = {"scene": compiled.scene}
    oq = compiled.object_qpos

    def on_step(world, obs):
        belief["scene"] = perceive_scene(world.model, world.data, camera, rng, belief["scene"])
        q = np.asarray(world.planar_qpos(), np.float32).copy()
        v = np.asarray(world.planar_qvel(), np.float32).copy()
        for k, i in enumerate(compiled.order):
            o = belief["scene"].objects[i]
            q[oq[k]] = (o.x, o.y, o.yaw)
            v[oq[k]] = 0.0
        return Observation(jnp.asarray(q), jnp.asarray(v))

    return on_step


def planner_config(method: str, args) -> dict:
    """Per-method settings from the command line."""
    if method == "rmpc":
        return {"samples": args.samples, "horizon": args.horizon, "shaping": args.shaping}
    if method == "mpc":
        return {"samples": args.samples, "horizon": args.horizon}
    if method == "open_loop":
        return {"samples": args.samples, "steps": args.steps}
    return {}


COMPILE_COST = 40  # one compilation costs about as much as this many episodes (for --workers)


def assign_units(units: list[tuple], parts: int) -> list[int]:
    """Share ``(method, template, scene count)`` units among ``parts`` processes.

    Longest-processing-time-first: each unit, largest first, goes to the least loaded part;
    a unit costs one compilation plus its episodes. Deterministic, so that every worker
    computes the same assignment.
    """
    load = [0] * parts
    owner = [0] * len(units)
    for u in sorted(range(len(units)), key=lambda u: (-units[u][2], u)):
        k = min(range(parts), key=lambda i: (load[i], i))
        owner[u] = k
        load[k] += COMPILE_COST + units[u][2]
    return owner


def run_workers(args, argv, out: pathlib.Path, total: int, initial: int) -> None:
    """Run ``--workers`` copies of this command, each on its share of the units."""
    from tqdm import tqdm

    env = dict(os.environ)
    # Processes sharing one accelerator must not each preallocate most of its memory.
    env.setdefault("XLA_PYTHON_CLIENT_MEM_FRACTION", f"{min(0.75, 0.9 / args.workers):.3f}")
    procs = []
    for i in range(args.workers):
        # Later flags win in argparse: the worker's --workers, --part and --resume override.
        cmd = [sys.executable, "-m", "experiments.sim_eval", *argv, "--workers", "1",
               "--part", f"{i}/{args.workers}", "--resume", str(out)]
        log = open(out / f"worker{i}.log", "w")
        procs.append((subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env), log))
    episodes = out / "episodes.jsonl"
    with tqdm(total=total, initial=initial, desc=f"episodes ({args.workers} workers)", unit="ep") as bar:
        while any(pr.poll() is None for pr, _ in procs):
            time.sleep(2.0)
            n = len(read_done(episodes)[1]) if episodes.exists() else 0
            bar.update(max(0, n - bar.n))
    failed = [i for i, (pr, _) in enumerate(procs) if pr.returncode]
    for _, log in procs:
        log.close()
    if failed:
        raise SystemExit(f"sim_eval: workers {failed} failed; see {out}/worker*.log "
                         f"(finished episodes are kept; rerun with --resume {out})")


def run(args, argv=None) -> dict | None:
    """Evaluate, writing results as they come; returns the summary (None in a worker)."""
    out = args.resume or args.out or pathlib.Path("results") / datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    out.mkdir(parents=True, exist_ok=True)
    items = load_scenes(args)
    scenes = {it["scene"]: it["obj"] for it in items}
    if args.part is None:
        (out / "scenes.json").write_text(json.dumps([it["obj"].to_dict() for it in items]))
        (out / "config.json").write_text(json.dumps(config(args), indent=2))
    episodes = out / "episodes.jsonl"
    rows, done = read_done(episodes)
    groups: dict = {}
    for it in items:
        groups.setdefault(it["obj"].template_key(), []).append(it)
    units = [(m, t, len(g)) for m in args.methods for t, g in groups.items()]
    total = len(items) * len(args.methods)
    initial = len(done & {(it["scene"], m) for it in items for m in args.methods})
    if args.part is None:
        note = " (quick default: first held-out scenes of one template; --scenes 500 for the study)" if args.quick else ""
        print(f"sim_eval: {len(items)} scenes in {len(groups)} template(s) x {len(args.methods)} methods, "
              f"world={args.world}, K={args.samples}, H={args.horizon}, T={args.steps}{note}", file=sys.stderr)
    if args.workers > 1:
        print(f"sim_eval: writing to {out}; {args.workers} worker processes", file=sys.stderr)
        run_workers(args, argv if argv is not None else sys.argv[1:], out, total, initial)
        rows, _ = read_done(episodes)
    else:
        if args.part is not None:
            owner = assign_units(units, args.part[1])
            units = [u for u, o in zip(units, owner) if o == args.part[0]]
        _evaluate(args, out, units, groups, done, rows, total, initial)
    if args.part is not None:
        return None
    rows = [r for r in rows if r["scene"] in scenes and r["method"] in args.methods]
    summary = write_summary(out, rows, args.methods)
    plot_recall(out, rows, args.methods)
    plot_trajectories(out, rows, scenes, args.methods)
    print(format_table(summary))
    return summary


# Flags that change what an episode does; a resumed run must repeat them (the others, e.g.
# --scenes, --methods, --workers or --batch, only choose or schedule the (scene, method) pairs).
RESUME_KEYS = ("scenes_file", "seed", "num_objects", "robot", "samples", "horizon", "steps",
               "world", "perception", "prune_pairs", "single_template", "pose_approach",
               "shaping")


def config(args) -> dict:
    """The parsed flags as written to ``config.json`` (paths as strings)."""
    return {k: (str(v) if isinstance(v, pathlib.Path) else v) for k, v in vars(args).items()}


def read_config(out: pathlib.Path) -> dict:
    """The ``config.json`` of the run in ``out``."""
    try:
        return json.loads((out / "config.json").read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise SystemExit(f"--resume: cannot read {out / 'config.json'}: {e}") from None


def saved_flags(saved: dict) -> dict:
    """A run's saved ``config.json`` as argparse defaults."""
    keep = RESUME_KEYS + ("scenes", "methods", "batch", "devices")
    flags = {k: saved[k] for k in keep if k in saved}
    if isinstance(flags.get("methods"), list):
        flags["methods"] = ",".join(flags["methods"])
    if flags.get("scenes_file") is not None:
        flags["scenes_file"] = pathlib.Path(flags["scenes_file"])
    return flags


def check_resume(saved: dict, args) -> None:
    """Refuse ``--resume`` with flags that would mix differently made episodes in one file."""
    new = config(args)
    diff = [k for k in RESUME_KEYS if k in saved and saved[k] != new[k]]
    if diff:
        raise SystemExit(f"--resume: this run's flags differ from {args.resume / 'config.json'}: "
                         + "; ".join(f"--{k.replace('_', '-')} was {saved[k]!r}, now {new[k]!r}"
                                     for k in diff)
                         + " (repeat the original flags, or write to a new --out)")


def _cpu_cap(size: int, method: str, args, nv: int, nd: int) -> int:
    """Cap a CPU batch of scenes so that jaxlib 0.10's LAPACK kernels run inline.

    Larger batched factorizations can deadlock XLA:CPU's thread pool (docs/benchmarks.md).
    """
    from rmpc_jax.rollout import cpu_safe_batch

    per_scene = args.samples if method in ("rmpc", "mpc", "open_loop") else 1
    cap = max(nd, cpu_safe_batch(nv) // per_scene // nd * nd)
    if size > cap:
        print(f"sim_eval: {method}: batch {size} -> {cap} scenes on CPU (K = {per_scene}, "
              f"nv = {nv}: larger batches can deadlock jaxlib 0.10's LAPACK kernels)",
              file=sys.stderr)
        return cap
    return size


def _evaluate(args, out, units, groups, done, rows, total, initial) -> None:
    """Run the episodes of ``units`` not yet in ``done``, appending rows as they finish."""
    import jax
    from tqdm import tqdm

    from rmpc_jax.episode import episode_fn, run_host_episodes, shard_scenes, stack_params
    from rmpc_jax.planners import make_planner, scene_params
    from rmpc_jax.scene import compile_scene
    from rmpc_jax.worlds import PerturbedWorld

    devices = jax.local_devices()
    if args.devices:
        if args.devices > len(devices):
            raise SystemExit(f"--devices: {args.devices} requested, {len(devices)} available")
        devices = devices[: args.devices]
    elif args.devices is None:
        devices = devices[:1]
    nd = len(devices)
    episodes = out / "episodes.jsonl"
    if args.part is None:
        print(f"sim_eval: writing to {out}; devices: {nd} x {devices[0].device_kind}", file=sys.stderr)
    bar = tqdm(total=total, initial=initial, desc="episodes", unit="ep", disable=args.part is not None)
    compiled_cache: dict = {}

    def compiled_of(it):
        if it["scene"] not in compiled_cache:
            compiled_cache[it["scene"]] = compile_scene(it["obj"], prune_obstacle_pairs=args.prune_pairs)
        return compiled_cache[it["scene"]]

    for method, tkey, _ in units:
        mi = args.methods.index(method)
        todo = [it for it in groups[tkey] if (it["scene"], method) not in done]
        if not todo:
            continue
        # One batch size per unit, a multiple of the device count; the last chunk is padded
        # to it so that every chunk reuses the one compiled call.
        size = len(todo) if args.batch == 0 else min(args.batch, len(todo))
        size = -(-size // nd) * nd
        first = compiled_of(todo[0])
        if devices[0].platform == "cpu":
            size = _cpu_cap(size, method, args, first.mj_model.nv, nd)
        planner = make_planner(first, method, pose_approach=args.pose_approach,
                               **planner_config(method, args))
        bar.set_postfix_str(f"{method} / {len(tkey[1])} objects: compiling")
        if args.part is not None:
            print(f"{time.strftime('%H:%M:%S')} {method} {tkey}: {len(todo)} scenes, batch {size}",
                  file=sys.stderr, flush=True)
        if args.world == "ideal":
            ep = jax.jit(jax.vmap(episode_fn(planner, args.steps)))
        else:
            step = jax.jit(jax.vmap(planner.step))
        for b in range(0, len(todo), size):
            chunk = todo[b : b + size]
            padded = chunk + [chunk[-1]] * (size - len(chunk))
            comp = [compiled_of(it) for it in padded]
            keys = jax.numpy.stack([
                jax.random.fold_in(jax.random.PRNGKey(args.seed), 1000 * it["scene"] + mi)
                for it in padded])  # fmt: skip
            params = stack_params([scene_params(c) for c in comp])
            t0 = time.time()
            if args.world == "ideal":
                batch_in = (params, keys)
                if nd > 1:
                    batch_in = shard_scenes(batch_in, devices)
                logs = ep(*batch_in)
                jax.block_until_ready(logs.success)
                worlds = None
            else:
                rngs = [np.random.default_rng([args.seed, it["scene"]]) for it in padded]
                worlds = [PerturbedWorld(c, r, planner.spec.substeps) for c, r in zip(comp, rngs)]
                hooks = [perception_hook(c, r) for c, r in zip(comp, rngs)] if args.perception else None
                logs = run_host_episodes(planner, worlds, args.steps, keys, params,
                                         step_fn=step, on_step=hooks)
            wall = (time.time() - t0) / len(chunk)
            for k, (it, c) in enumerate(zip(chunk, comp[: len(chunk)])):
                row = episode_row(it, method, args.world, logs, k, c, wall)
                if worlds is not None:
                    row["tipped"] = int(worlds[k].tipped().sum())
                    row["world_resets"] = worlds[k].resets
                append_row(episodes, row)
                rows.append(row)
                bar.update(1)
            bar.set_postfix_str(f"{method}")
    bar.close()


def main(argv=None) -> None:
    """Entry point."""
    args = parse_args(argv)
    t0 = time.time()
    run(args, argv)
    print(f"sim_eval: done in {time.time() - t0:.0f} s", file=sys.stderr)


if __name__ == "__main__":
    main()
