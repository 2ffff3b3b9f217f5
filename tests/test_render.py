"""One episode drawn from above as a GIF, for the RC car (``python -m experiments.render_episode``).

Uses the ``direct`` planner (no look-ahead) so that it compiles little.
"""

import json
import os
import pathlib
import subprocess
import sys

import pytest
from PIL import Image

from rmpc_jax.analysis.render import record_episode, summary_path
from rmpc_jax.scene import Scene, compile_scene

ROOT = pathlib.Path(__file__).resolve().parents[1]
STEPS = 6


def _car_scene():
    return Scene.from_dict(
        {
            "version": 1,
            "workspace": {"x": [-0.6, 0.8], "y": [-0.5, 0.5]},
            "robot": {"kind": "rccar", "x": -0.45, "y": 0.0, "yaw": 0.0},
            "objects": [{"category": "box", "size": [0.08, 0.12, 0.08], "x": 0.0, "y": 0.0}],
            "target": 0,
            "goal": {"x": 0.5, "y": 0.0, "tolerance": 0.05},
        }
    )


def _cli(args):
    return subprocess.run([sys.executable, "-m", "experiments.render_episode", *map(str, args)],
                          cwd=ROOT, env=dict(os.environ, JAX_PLATFORMS="cpu"), capture_output=True,
                          text=True, timeout=900)  # fmt: skip


def test_gif_has_one_frame_per_state_and_a_summary(tmp_path):
    scene = tmp_path / "scene.json"
    scene.write_text(_car_scene().to_json())
    out = tmp_path / "ep.gif"
    res = _cli(["--scene", scene, "--method", "direct", "--steps", STEPS, "--out", out])
    assert res.returncode == 0, res.stderr[-3000:]
    summary = json.loads(summary_path(out).read_text())
    assert summary["robot"] == "rccar" and summary["method"] == "direct"
    assert summary["steps"] == STEPS  # the box is 0.45 m from the car: no success in 0.6 s
    with Image.open(out) as gif:
        assert gif.n_frames == STEPS + 1  # the initial state and one frame per control step
        assert gif.size[0] > 100


def test_lookahead_is_only_for_rmpc(tmp_path):
    compiled = compile_scene(_car_scene())
    with pytest.raises(ValueError, match="--lookahead"):
        record_episode(compiled, "mpc", lookahead=True)
    with pytest.raises(ValueError, match="--steps"):
        record_episode(compiled, "direct", steps=0)
    with pytest.raises(ValueError, match="search='sample' only"):
        record_episode(compiled, "rmpc", lookahead=True, search={"search": "cem"})
    with pytest.raises(ValueError, match="only for rmpc"):
        record_episode(compiled, "rmp", search={"search": "cem"})
    bad = (["--method", "mpc", "--lookahead"], ["--steps", "0"], ["--lookahead", "--search", "cem"],
           ["--search", "sample", "--iterations", "3"], ["--disturbance", "-1"],
           ["--table-friction", "square"])  # fmt: skip
    procs = [subprocess.Popen([sys.executable, "-m", "experiments.render_episode", "--scene", "x.json",
                               *args], cwd=ROOT, env=dict(os.environ, JAX_PLATFORMS="cpu"),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for args in bad]  # fmt: skip (side by side: each is mostly a Python start and imports)
    for args, proc in zip(bad, procs):
        _, err = proc.communicate(timeout=900)
        assert proc.returncode == 2 and "error:" in err, (args, err[-1000:])
