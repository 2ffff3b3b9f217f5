"""experiments.render_episode: one episode drawn from above as a GIF, for the RC car.

Uses the ``direct`` planner (no look-ahead) so that it compiles little.
"""

import json

import pytest
from PIL import Image

from experiments import render_episode
from rmpc_jax.scene import Scene

STEPS = 6


def _car_scene(tmp_path):
    scene = Scene.from_dict(
        {
            "version": 1,
            "workspace": {"x": [-0.6, 0.8], "y": [-0.5, 0.5]},
            "robot": {"kind": "rccar", "x": -0.45, "y": 0.0, "yaw": 0.0},
            "objects": [{"category": "box", "size": [0.08, 0.12, 0.08], "x": 0.0, "y": 0.0}],
            "target": 0,
            "goal": {"x": 0.5, "y": 0.0, "tolerance": 0.05},
        }
    )
    path = tmp_path / "scene.json"
    path.write_text(scene.to_json())
    return path


def test_gif_has_one_frame_per_state_and_a_summary(tmp_path):
    scene = _car_scene(tmp_path)
    out = tmp_path / "ep.gif"
    render_episode.main(
        ["--scene", str(scene), "--method", "direct", "--steps", str(STEPS), "--out", str(out)]
    )
    summary = json.loads(render_episode.summary_path(out).read_text())
    assert summary["robot"] == "rccar" and summary["method"] == "direct"
    assert summary["steps"] == STEPS  # the box is 0.45 m from the car: no success in 0.6 s
    with Image.open(out) as gif:
        assert gif.n_frames == STEPS + 1  # the initial state and one frame per control step
        assert gif.size[0] > 100


def test_lookahead_is_only_for_rmpc(tmp_path):
    with pytest.raises(SystemExit):
        render_episode.parse_args(["--scene", "x.json", "--method", "mpc", "--lookahead"])
    with pytest.raises(SystemExit):
        render_episode.parse_args(["--scene", "x.json", "--steps", "0"])
