"""A study's reports: the summary with its world counts, the table and the figures."""

import csv
import json

import numpy as np
from PIL import Image

from rmpc_jax.scene import random_scene
from rmpc_jax.study import report


def _rows(scene, method, n, diverged=None):
    """``n`` episode rows of ``scene`` (index 0) for ``method``, staying where they started."""
    objs = [[o.x, o.y, o.yaw] for o in (scene.objects[i] for i in scene.compiled_order())]
    out = []
    for k in range(n):
        r = {"scene": 0, "method": method, "success": k % 2 == 0, "steps": 4 + k, "wall_s": 2.0 * k,
             "collision_events": k % 3, "collision_ratio": (k % 3) / 4, "final_distance": 0.1 * k,
             "nan_count": 0, "robot_path": [[0.0, 0.0], [0.1, 0.0]],
             "target_path": [objs[0][:2], objs[0][:2]], "objects_final": objs}  # fmt: skip
        if diverged is not None:
            r["diverged"] = diverged(k)
        out.append(r)
    return out


def test_summary_counts_diverged_worlds(tmp_path):
    scene = random_scene(0, num_objects=2)
    rows = _rows(scene, "direct", 5, diverged=lambda k: k in (1, 4)) + _rows(scene, "rmp", 3)
    summary = report.write_summary(tmp_path, rows, ("rmp", "direct"))
    assert list(summary) == ["rmp", "direct"]
    assert summary["direct"]["diverged"] == 2 and summary["rmp"]["diverged"] == 0
    assert summary["direct"]["trials"] == 5 and summary["direct"]["success_rate"] == 0.6
    assert summary["direct"]["wall_s_mean"] == 4.0 and summary["rmp"]["steps_mean"] == 5.0
    assert json.loads((tmp_path / "summary.json").read_text()) == summary
    with open(tmp_path / "summary.csv") as f:
        table = list(csv.DictReader(f))
    assert [t["method"] for t in table] == ["rmp", "direct"] and table[1]["diverged"] == "2"
    text = report.format_table(summary)
    assert text.splitlines()[0].split()[-1] == "div" and text.splitlines()[-1].split()[-1] == "2"


def test_figures_are_written(tmp_path):
    scene = random_scene(0, num_objects=2)
    rows = _rows(scene, "direct", 3) + _rows(scene, "rmp", 2)
    report.plot_recall(tmp_path, rows, ("rmp", "direct"))
    report.plot_trajectories(tmp_path, rows, {0: scene}, ("rmp", "direct"))
    for name, size in (("recall_collision.png", (900, 340)), ("recall_collision_success.png", (900, 340)),
                       ("trajectories.png", (468, 216))):  # fmt: skip
        with Image.open(tmp_path / name) as im:
            assert im.size == size, name
            assert np.asarray(im.convert("L")).std() > 1.0  # something is drawn
    report.plot_trajectories(tmp_path / "none", [], {}, ("rmp",))  # no rows: no figure, no error
