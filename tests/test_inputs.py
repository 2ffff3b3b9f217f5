"""Bad study input fails with an error that names the field, before ``--out`` is written.

Each case of issue #56's item 8 once ran into a traceback after ``config.json`` was
written. Every test here goes through ``sim_eval``'s entry point (or :func:`run_study`),
checks the error type and the field it names, and that ``--out`` was never created. No
episode runs and nothing compiles.
"""

import copy
import json

import jax
import numpy as np
import pytest

from experiments import sim_eval
from rmpc_jax.robots import ROBOTS
from rmpc_jax.scene import Scene
from rmpc_jax.scene.schema import MAX_COORDINATE
from rmpc_jax.study import store
from rmpc_jax.study.budget import BUDGET_FACTOR, MAX_STEPS, auto_steps, path_steps
from rmpc_jax.study.config import MIN_GPU_SHARE, SEED_LIMIT, ConfigError, EvalConfig
from rmpc_jax.study.evaluate import run_study
from rmpc_jax.study.scenes import load_scenes

SCENE = {
    "version": 1,
    "workspace": {"x": [-1.0, 1.0], "y": [-1.0, 1.0]},
    "robot": {"kind": "pusher", "x": -0.8, "y": 0.0, "yaw": 0.0},
    "objects": [{"category": "wood_block", "x": 0.0, "y": 0.0, "yaw": 0.0}],
    "target": 0,
    "goal": {"x": 0.6, "y": 0.0, "tolerance": 0.05},
}


def _scenes_file(tmp_path, **changes):
    """A scenes file of one ``SCENE`` with ``changes`` (``{"robot": {...}}`` updates the robot)."""
    scene = copy.deepcopy(SCENE)
    for key, value in changes.items():
        scene[key] = {**scene[key], **value} if isinstance(value, dict) else value
    path = tmp_path / "scenes.json"
    path.write_text(json.dumps([scene]))
    return path


def _refused(argv, out, capsys, monkeypatch) -> str:
    """``sim_eval`` on ``argv --out out --methods direct``: its usage error; nothing written."""
    monkeypatch.delenv("XLA_FLAGS", raising=False)  # main sets it once the flags parse
    with pytest.raises(SystemExit) as e:
        sim_eval.main([*argv, "--methods", "direct", "--out", str(out)])
    assert e.value.code == 2
    assert not out.exists()
    return capsys.readouterr().err


@pytest.mark.parametrize("argv", [["--seed", "-1", "--world", "perturbed"], ["--seed", str(2**64)]])
def test_a_seed_outside_32_bits_is_refused(tmp_path, capsys, monkeypatch, argv):
    out = tmp_path / "out"
    assert "--seed: an integer in [0, 2**32)" in _refused([*argv, "--scenes", "1"], out, capsys, monkeypatch)
    with pytest.raises(ConfigError, match=r"--seed: an integer in \[0, 2\*\*32\)"):
        EvalConfig.from_flags(seed=int(argv[1]), world=argv[3] if len(argv) > 2 else "ideal")
    # The bound is the libraries': numpy's SeedSequence refuses negative entropy, and JAX's
    # 32-bit PRNGKey would give seed 2**32 the keys of seed 0.
    with pytest.raises(ValueError, match="non-negative"):
        np.random.default_rng([-1, 0])
    assert np.array_equal(jax.random.PRNGKey(SEED_LIMIT), jax.random.PRNGKey(0))
    assert EvalConfig.from_flags(seed=SEED_LIMIT - 1).world.seed == SEED_LIMIT - 1


def test_a_gpu_share_too_small_to_run_a_task_is_refused(tmp_path, capsys, monkeypatch):
    out = tmp_path / "out"
    argv = ["--cluster", "ray", "--gpus-per-task", "0.00001", "--scenes", "1"]
    assert "--gpus-per-task: 0 (CPU tasks) or a share of at least 0.01" in _refused(argv, out, capsys,
                                                                                     monkeypatch)  # fmt: skip
    for share in (1e-5, MIN_GPU_SHARE / 2, float("inf")):
        with pytest.raises(ConfigError, match="--gpus-per-task"):
            EvalConfig.from_flags(cluster="ray", gpus_per_task=share)
    for share in (0.0, MIN_GPU_SHARE, 0.25, 1.0):
        assert EvalConfig.from_flags(cluster="ray", gpus_per_task=share).run.gpus_per_task == share


def _scenes_file_refused(tmp_path, capsys, monkeypatch, says: str, match: str, **changes) -> None:
    """A scenes file of ``SCENE`` with ``changes``, refused by ``sim_eval`` and ``run_study``.

    ``sim_eval`` says ``says``, ``run_study`` raises a :class:`ConfigError` matching ``match``;
    neither writes the run's folder.
    """
    path = _scenes_file(tmp_path, **changes)
    out = tmp_path / "out"
    assert says in _refused(["--scenes-file", str(path)], out, capsys, monkeypatch)
    with pytest.raises(ConfigError, match=match):
        run_study(EvalConfig.from_flags(scenes_file=path, methods=("direct",), out=out), progress=False)
    assert not out.exists()


def test_a_robot_kind_that_is_no_name_is_refused(tmp_path, capsys, monkeypatch):
    says = "--scenes-file: scenes[0]: scene.robot.kind: expected a robot kind's name, got ['pusher']"
    _scenes_file_refused(tmp_path, capsys, monkeypatch, says, r"scenes\[0\]: scene\.robot\.kind",
                         robot={"kind": ["pusher"]})  # fmt: skip
    with pytest.raises(ValueError, match="scene.robot.kind: expected"):
        Scene.from_dict({**SCENE, "robot": {**SCENE["robot"], "kind": {"pusher": 1}}})


def test_a_workspace_beyond_a_kilometre_is_refused(tmp_path, capsys, monkeypatch):
    says = "--scenes-file: scenes[0]: scene.workspace.x: must lie within +-1000 m"
    _scenes_file_refused(tmp_path, capsys, monkeypatch, says, r"scenes\[0\]: scene\.workspace\.x",
                         workspace={"x": [-1e308, 1e308], "y": [-1e308, 1e308]})  # fmt: skip
    with pytest.raises(ValueError, match="scene.workspace.y: must lie within"):
        Scene.from_dict({**SCENE, "workspace": {"x": [-1.0, 1.0], "y": [-1.0, 2 * MAX_COORDINATE]}})
    edge = Scene.from_dict({**SCENE, "workspace": {"x": [-MAX_COORDINATE, 1.0], "y": [-1.0, 1.0]}})
    assert edge.workspace.x == (-MAX_COORDINATE, 1.0)


def _far_scene(tmp_path):
    """A valid 900 m table: the robot at one end, the target at the other, the goal back home."""
    return _scenes_file(tmp_path, workspace={"x": [-450.0, 450.0], "y": [-1.0, 1.0]},
                        robot={"x": -449.0}, objects=[{"category": "wood_block", "x": 449.0, "y": 0.0}],
                        goal={"x": -448.0, "y": 0.0})  # fmt: skip


def test_a_scene_whose_budget_passes_the_cap_is_refused(tmp_path, capsys, monkeypatch):
    path = _far_scene(tmp_path)
    scene = Scene.from_dict(json.loads(path.read_text())[0])  # a valid scene ...
    t = auto_steps(scene)  # ... whose budget every scene of its template would run:
    assert t == 299_167 > MAX_STEPS  # ceil(5 x (898 + 897) m / (0.3 m/s x 0.1 s))
    out = tmp_path / "out"
    says = f"--scenes-file: scenes[0]: --steps auto: T = {t} control steps"
    err = _refused(["--scenes-file", str(path)], out, capsys, monkeypatch)
    assert says in err and f"above MAX_STEPS = {MAX_STEPS}" in err
    with pytest.raises(ConfigError, match=r"scenes\[0\]: --steps auto: T = 299167"):
        run_study(EvalConfig.from_flags(scenes_file=path, methods=("direct",), out=out), progress=False)
    assert not out.exists()
    # A fixed T below the cap runs it (the episode just ends there).
    assert len(load_scenes(EvalConfig.from_flags(scenes_file=path, steps=80))) == 1


def test_a_fixed_budget_passes_the_cap_no_further(tmp_path, capsys, monkeypatch):
    out = tmp_path / "out"
    argv = ["--steps", str(MAX_STEPS + 1), "--scenes", "1"]
    assert f"--steps: at most MAX_STEPS = {MAX_STEPS} control steps" in _refused(argv, out, capsys, monkeypatch)
    assert EvalConfig.from_flags(steps=MAX_STEPS).world.steps == MAX_STEPS


def test_the_cap_lies_above_every_robot_floor_and_a_vanishing_speed_is_refused(tmp_path):
    assert all(kind.BUDGET_FLOOR <= MAX_STEPS for kind in ROBOTS.values())
    # The default table's longest path (corner to corner and back) is well within the cap.
    corner = Scene.from_dict({**SCENE, "robot": {**SCENE["robot"], "x": -0.9, "y": -0.9},
                              "objects": [{"category": "wood_block", "x": 0.85, "y": 0.85}],
                              "goal": {"x": -0.85, "y": -0.85}})  # fmt: skip
    assert BUDGET_FACTOR * path_steps(corner) < MAX_STEPS / 3
    # max_speed 1e-308 makes an infinite budget: refused, not an OverflowError.
    path = _scenes_file(tmp_path, robot={"max_speed": 1e-308})
    with pytest.raises(ConfigError, match=r"scenes\[0\]: --steps auto: T = inf"):
        load_scenes(EvalConfig.from_flags(scenes_file=path))


def test_scene_seeds_draw_those_scenes_in_order_and_bad_ones_are_refused(tmp_path, capsys, monkeypatch):
    from rmpc_jax.scene import random_scene

    seeds = tmp_path / "seeds.json"
    seeds.write_text(json.dumps([7, 3, 11]))
    cfg, _ = sim_eval.parse_args(["--scene-seeds", str(seeds), "--scenes", "2", "--robot", "rccar"])
    assert cfg.world.scene_seeds == (7, 3, 11) and not cfg.world.quick
    items = load_scenes(cfg)
    assert [(it["scene"], it["seed"]) for it in items] == [(0, 7), (1, 3)]
    assert items[1]["obj"].to_dict() == random_scene(3, num_objects=3, robot="rccar").to_dict()
    assert sim_eval.parse_args(["--scene-seeds", "5:8"])[0].world.scene_seeds == (5, 6, 7)
    # What config.json holds (a list) reads back as the same seeds on --resume, and a
    # resume with other seeds is refused.
    run = tmp_path / "run"
    run.mkdir()
    saved = json.loads(json.dumps(EvalConfig.from_flags(scene_seeds=[5, 6], scenes=2).to_json()))
    (run / "config.json").write_text(json.dumps(saved))
    resumed, _ = sim_eval.parse_args(["--resume", str(run)])
    assert resumed.world.scene_seeds == (5, 6) and saved["scene_seeds"] == [5, 6]
    store.check_resume(saved, resumed.to_json(), run)
    with pytest.raises(ValueError, match="--scene-seeds was \\[5, 6\\], now \\[5, 7\\]"):
        store.check_resume(saved, EvalConfig.from_flags(scene_seeds=[5, 7], scenes=2).to_json(), run)
    for bad, says in ((json.dumps([1, 1]), "seed 1 is given twice"), (json.dumps([]), "non-empty"),
                      (json.dumps([-1]), "not a scene seed"), (json.dumps(["3"]), "not a scene seed"),
                      (json.dumps({"a": 1}), "non-empty list")):  # fmt: skip
        seeds.write_text(bad)
        err = _refused(["--scene-seeds", str(seeds)], tmp_path / "o", capsys, monkeypatch)
        assert "--scene-seeds: " in err and says in err, (bad, err)
    for spec, says in (("8:5", "expected A:B"), (str(tmp_path / "none.json"), "cannot read")):
        assert f"--scene-seeds: {says}" in _refused(["--scene-seeds", spec], tmp_path / "o", capsys, monkeypatch)
    assert "--scenes: 4 asked for, --scene-seeds gives 3" in _refused(
        ["--scene-seeds", "0:3", "--scenes", "4"], tmp_path / "o", capsys, monkeypatch)  # fmt: skip
    assert "--scene-seeds: give either it or --scenes-file" in _refused(
        ["--scene-seeds", "0:3", "--scenes-file", str(_scenes_file(tmp_path))], tmp_path / "o", capsys,
        monkeypatch)  # fmt: skip


def test_strata_draws_the_first_seeds_of_each_stratum(tmp_path):
    from experiments import strata
    from rmpc_jax.scene import random_scene
    from rmpc_jax.scene.geometry import straight_push_blocked

    got = strata.draw("rccar", 3, range(0, 200), {"obstacle": 3, "clear": 2})
    blocked = {s: straight_push_blocked(random_scene(s, num_objects=3, robot="rccar")) for s in range(200)}
    assert [s for s in got if got[s] == "obstacle"] == [s for s in range(200) if blocked[s]][:3]
    assert [s for s in got if got[s] == "clear"] == [s for s in range(200) if not blocked[s]][:2]
    out = tmp_path / "seeds.json"
    strata.main(["--robot", "rccar", "--seeds", "0:200", "--obstacle", "3", "--clear", "2", "--out", str(out)])
    assert json.loads(out.read_text()) == sorted(got, key=lambda s: (got[s] != "obstacle", s))
    with pytest.raises(ValueError, match="holds only"):
        strata.draw("rccar", 3, range(0, 3), {"obstacle": 3})


def test_the_warp_back_end_is_refused_where_it_cannot_run(tmp_path, capsys, monkeypatch):
    """``--backend warp`` without warp-lang, or with more than one scene per call: refused by name."""
    import importlib.util

    from rmpc_jax.study import methods

    out = tmp_path / "out"
    installed = importlib.util.find_spec("warp") is not None
    argv = ["--backend", "warp", "--scenes", "1"] + ([] if not installed else ["--batch", "2"])
    says = "needs warp-lang" if not installed else "steps one scene's model per call"
    assert says in _refused(argv, out, capsys, monkeypatch)
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: object() if name == "warp" else real(name, *a))
    for kw in ({"batch": 0}, {"batch": 4}, {"devices": 2}):
        with pytest.raises(ConfigError, match="--backend: 'warp' steps one scene's model per call"):
            EvalConfig.from_flags(backend="warp", **kw)
    assert EvalConfig.from_flags(backend="warp").planner.backend == "warp"  # warp-lang "installed", one scene per call
    # auto: Warp only for runs of one scene per call on one device; said with the reason.
    monkeypatch.setattr("rmpc_jax.physics.backend.fastest_backend", lambda: ("warp", "a GPU with warp-lang"))
    said = []
    assert methods.resolve_backend("auto", 1, None, said.append) == "warp"
    assert methods.resolve_backend("auto", 0, None, said.append) == "mjx"
    assert said[0] == "--backend auto: warp (a GPU with warp-lang)" and "batches more" in said[1]
    assert methods.resolve_backend("c", 0) == "c"
