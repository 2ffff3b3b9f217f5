"""Reports of a study run: ``summary.json``/``summary.csv``, a text table and the figures.

Every function reads episode rows as written to ``episodes.jsonl``
(:mod:`rmpc_jax.study.store`). The figures are drawn on plain ``matplotlib.figure.Figure``
objects with the Agg canvas, so that no global backend is chosen for the caller.
"""

from __future__ import annotations

import csv
import json
import math
import pathlib
from collections.abc import Sequence

import numpy as np

from rmpc_jax.metrics import recall_at, summarize_method


def summarize(rows: Sequence[dict], methods: Sequence[str]) -> dict:
    """Per-method summary: :func:`rmpc_jax.metrics.summarize_method` plus world counts.

    ``diverged`` counts the episodes whose world diverged (a row's ``diverged`` flag; a row
    without one did not: an ideal-world row has one only where it diverged). Such an episode
    is no success and, where its state became non-finite, not collision-free
    (:mod:`rmpc_jax.loop.log`), in every count and recall here. ``wall_s_mean`` is
    the mean time per episode (a row's ``wall_s``: its batch's wall time over the batch's
    episodes, compilation included) and ``steps_mean`` the mean control steps run (None
    without rows that say).
    """
    out = {}
    for m in methods:
        mine = [r for r in rows if r["method"] == m]
        walls = [r["wall_s"] for r in mine if "wall_s" in r]
        out[m] = {
            **summarize_method(mine),
            "diverged": sum(bool(r.get("diverged")) for r in mine),
            "wall_s_mean": float(np.mean(walls)) if walls else None,
            "steps_mean": float(np.mean([r["steps"] for r in mine])) if mine else None,
        }
    return out


def write_summary(out: pathlib.Path, rows: list[dict], methods: Sequence[str]) -> dict:
    """Write ``summary.json`` and ``summary.csv`` (one entry per method); returns the summary."""
    summary = summarize(rows, methods)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    cols = ["method"] + list(next(iter(summary.values())).keys())
    with open(out / "summary.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for m, s in summary.items():
            w.writerow([m] + [s[c] for c in cols[1:]])
    return summary


def format_table(summary: dict) -> str:
    """A plain-text table of the main numbers of a summary."""
    head = f"{'method':<10} {'trials':>6} {'success':>8} {'coll.mean':>9} {'coll.med':>8} " \
           f"{'final.d':>8} {'R@0':>5} {'R@10':>5} {'R@30':>5} {'NaN':>4} {'div':>4}"  # fmt: skip
    lines = [head, "-" * len(head)]
    for m, s in summary.items():
        lines.append(
            f"{m:<10} {s['trials']:>6} {s['success_rate']:>8.2f} {s['collision_ratio_mean']:>9.3f} "
            f"{s['collision_ratio_median']:>8.3f} {s['final_distance_mean']:>8.3f} "
            f"{s['all_recall@0']:>5.2f} {s['all_recall@10']:>5.2f} {s['all_recall@30']:>5.2f} "
            f"{s['nan_count']:>4} {s.get('diverged', 0):>4}"
        )
    return "\n".join(lines)


def _figure(**kw):
    """A ``Figure`` on the Agg canvas (no pyplot, no global backend)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(**kw)
    FigureCanvasAgg(fig)
    return fig


def plot_recall(out: pathlib.Path, rows: list[dict], methods: Sequence[str]) -> None:
    """The paper's Figs. 4 and 5: recall against the collision-ratio threshold.

    Writes ``recall_collision.png`` (all trials) and ``recall_collision_success.png``
    (successful trials) into ``out``, each with two panels: k from 0 to 10 % (where the
    methods part, and the study's k = 0, 5, 10 % are marked) and the whole 0-100 %.
    """
    panels = ((np.linspace(0, 10, 201), "k up to 10 %"), (np.linspace(0, 100, 401), "k up to 100 %"))
    for name, only_success, title in (
        ("recall_collision.png", False, "all trials"),
        ("recall_collision_success.png", True, "successful trials"),
    ):
        fig = _figure(figsize=(9.0, 3.4), dpi=100)
        axes = fig.subplots(1, 2, sharey=True)
        for ax, (ks, label) in zip(axes, panels):
            for i, m in enumerate(methods):
                r = [x for x in rows if x["method"] == m]
                if not r:
                    continue
                rec = recall_at([x["collision_ratio"] for x in r], ks,
                                [x["success"] for x in r] if only_success else None)  # fmt: skip
                ax.plot(ks, list(rec.values()), label=m, color=f"C{i}", drawstyle="steps-post")
            ax.set_xlim(ks[0], ks[-1])
            ax.set_xlabel("collision ratio threshold k (%)")
            ax.set_title(label, fontsize=8)
            ax.set_ylim(-0.02, 1.02)
            ax.grid(alpha=0.3)
        for k in (0, 5, 10):
            axes[0].axvline(k, color="0.6", lw=0.6, ls=":")
        axes[0].set_ylabel("recall")
        axes[1].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0))
        fig.suptitle(f"Recall at k% collision ratio ({title})", fontsize=9)
        fig.tight_layout()
        fig.savefig(out / name)


def plot_trajectories(out: pathlib.Path, rows: list[dict], scenes: dict, methods: Sequence[str],
                      max_scenes: int = 3) -> None:  # fmt: skip
    """Top-down plots of a few episodes (like the paper's Fig. 6): ``trajectories.png``.

    Args:
      out: the folder to write into.
      rows: episode rows.
      scenes: ``{scene index: Scene}`` of the rows' ``scene`` fields.
      methods: one column per method.
      max_scenes: one row per scene, the lowest scene indices first.
    """
    from matplotlib import patches as mpatches

    ids = sorted({r["scene"] for r in rows})[:max_scenes]
    if not ids:
        return
    fig = _figure(figsize=(2.6 * len(methods), 2.4 * len(ids)), dpi=90)
    axes = fig.subplots(len(ids), len(methods), squeeze=False)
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
                                                   fc=face, ec=edge, alpha=0.6)  # fmt: skip
                    ax.add_patch(patch)
            g = scene.goal
            ax.add_patch(mpatches.Circle((g.x, g.y), g.tolerance, fc="none", ec="tab:green", lw=1.5))
            if r is not None:
                rp, tp = np.array(r["robot_path"]), np.array(r["target_path"])
                ax.plot(rp[:, 0], rp[:, 1], "b-", lw=1)
                ax.plot(tp[:, 0], tp[:, 1], "r-", lw=1)
                ax.set_title(f"{m} s{sid}: {'ok' if r['success'] else 'fail'}, "
                             f"coll {r['collision_ratio']:.2f}", fontsize=7)  # fmt: skip
            ws = scene.workspace
            ax.set_xlim(*ws.x)
            ax.set_ylim(*ws.y)
            ax.set_aspect("equal")
            ax.tick_params(labelsize=5)
    fig.tight_layout()
    fig.savefig(out / "trajectories.png")
