"""The evaluation command: output schema, resume without loss or duplicates, reproducibility.

The command runs as a subprocess (``python -m experiments.sim_eval``), as a user runs it;
the subprocesses share one JAX compilation cache so that each unit compiles once. What the
store does (resume, refusals, workers, a killed run) does not depend on the world, so those
tests run the perturbed world without perception (C MuJoCo; each unit compiles only its
planner step); the ideal world's batched MJX episode runs through the command in
:func:`test_ideal_world_resumed_batches_as_the_uninterrupted_run`.
"""

import json
import os
import pathlib
import random
import re
import shutil
import signal
import subprocess
import sys
import time

import jax
import numpy as np
import pytest

from rmpc_jax.loop import PerturbedWorld
from rmpc_jax.loop.host import WORLD_VERSION
from rmpc_jax.loop.perception import perception_hook
from rmpc_jax.metrics import recall_at, summarize_method
from rmpc_jax.planners import METHODS
from rmpc_jax.planners.defaults import STUDY
from rmpc_jax.scene import compile_scene, random_scene
from rmpc_jax.study import store
from rmpc_jax.study.batching import cpu_cap, unit_batch_size
from rmpc_jax.study.config import PLANNER_KEYS, ConfigError, EvalConfig
from rmpc_jax.study.evaluate import run_study
from rmpc_jax.study.methods import check_planner_keys, planner_config, resolve_backend
from rmpc_jax.study.runner import assign_units
from rmpc_jax.study.store import saved_flags

ROOT = pathlib.Path(__file__).resolve().parents[1]
ROW_KEYS = {
    "scene", "seed", "method", "world", "template", "num_objects", "success", "steps",
    "collision_events", "collision_ratio", "final_distance", "nan_count", "tied_steps", "wall_s",
    "robot_path", "target_path", "objects_final", "order", "T", "batch", "host", "code",
}  # fmt: skip
# Two scenes of one template, two cheap methods: two units, each compiled once.
SMALL = ["--scenes", "2", "--single-template", "--num-objects", "2", "--steps", "6"]
ARGS = [*SMALL, "--methods", "rmp,direct", "--world", "perturbed", "--no-perception"]
# The library's EvalConfig of ARGS.
FLAGS = dict(scenes=2, single_template=True, num_objects=2, steps=6, methods=("rmp", "direct"),
             world="perturbed", perception=False)  # fmt: skip


@pytest.fixture(scope="module")
def jax_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("jax_cache")


def _env(cache):
    env = dict(os.environ, JAX_PLATFORMS="cpu", PYTHONUNBUFFERED="1")
    if cache is not None:
        env["JAX_COMPILATION_CACHE_DIR"] = str(cache)
    return env


def _cli(args, cache, check=True, timeout=900):
    """Run ``python -m experiments.sim_eval args``; the finished process."""
    res = subprocess.run([sys.executable, "-m", "experiments.sim_eval", *map(str, args)],
                         cwd=ROOT, env=_env(cache), capture_output=True, text=True,
                         timeout=timeout)  # fmt: skip
    if check:
        assert res.returncode == 0, res.stderr[-3000:]
    return res


def _lines(folder):
    return (folder / "episodes.jsonl").read_text().splitlines()


def _episodes(folder):
    """``{(scene, method): row without wall_s}``, checking that no pair appears twice."""
    rows = [json.loads(x) for x in _lines(folder)]
    out = {(r["scene"], r["method"]): {k: v for k, v in r.items() if k != "wall_s"} for r in rows}
    assert len(out) == len(rows), "a (scene, method) pair appears twice"
    return out


def _copy_run(src, dst, names=("scenes.json", "config.json", "episodes.jsonl")):
    dst.mkdir(parents=True, exist_ok=True)
    for name in names:
        shutil.copy(src / name, dst / name)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory, jax_cache):
    out = tmp_path_factory.mktemp("eval")
    _cli(ARGS + ["--out", out], jax_cache)
    return out


def test_outputs_and_schema(tiny_run):
    rows = [json.loads(x) for x in _lines(tiny_run)]
    assert len(rows) == 4
    assert {(r["scene"], r["method"]) for r in rows} == {(s, m) for s in (0, 1) for m in ("rmp", "direct")}
    for r in rows:
        assert ROW_KEYS <= set(r) and r["world"] == "perturbed"
        assert 1 <= r["steps"] <= 6
        assert r["collision_ratio"] == pytest.approx(r["collision_events"] / r["steps"])
        assert len(r["robot_path"]) == r["steps"] + 1
    summary = json.loads((tiny_run / "summary.json").read_text())
    assert set(summary) == {"rmp", "direct"}
    for s in summary.values():
        assert s["trials"] == 2 and s["diverged"] == 0
        for k in (0, 5, 10, 20, 30, 50):
            assert 0.0 <= s[f"success_recall@{k}"] <= s[f"all_recall@{k}"] <= 1.0
    assert (tiny_run / "summary.csv").read_text().startswith("method,trials,success_rate")
    for png in ("recall_collision.png", "recall_collision_success.png", "trajectories.png",
                "success_by_steps.png"):
        assert (tiny_run / png).stat().st_size > 1000
    curves = json.loads((tiny_run / "success_by_steps.json").read_text())
    assert curves["grid"] == list(range(1, 7))  # --steps 6
    for m, c in curves["success"].items():  # the last budget is the run's own success
        assert c[-1] == pytest.approx(summary[m]["success_rate"])
    scenes = json.loads((tiny_run / "scenes.json").read_text())
    assert len(scenes) == 2 and scenes[0]["version"] == 1


def test_resume_after_interruption_loses_and_duplicates_nothing(tiny_run, tmp_path, jax_cache):
    full = _lines(tiny_run)
    # An interrupted run: the first three episodes finished, the fourth was cut mid-write.
    _copy_run(tiny_run, tmp_path, ("scenes.json", "config.json"))
    (tmp_path / "episodes.jsonl").write_text("\n".join(full[:3]) + "\n" + full[3][:25])
    _cli(ARGS + ["--resume", tmp_path], jax_cache)
    assert _lines(tmp_path)[:3] == full[:3]
    assert _episodes(tmp_path) == _episodes(tiny_run)
    # Resuming a finished run adds nothing.
    _cli(ARGS + ["--resume", tmp_path], jax_cache)
    assert len(_lines(tmp_path)) == 4
    # Each run's machine is kept, with the episodes there before it.
    hosts = json.loads((tmp_path / "config.json").read_text())["hosts"]
    assert [h["from_episode"] for h in hosts] == [0, 3, 4]
    assert all(h["cores"] >= 1 and h["numpy"] == np.__version__ for h in hosts)


def test_resume_refuses_different_flags(tiny_run, tmp_path, jax_cache):
    _copy_run(tiny_run, tmp_path)
    before = (tmp_path / "episodes.jsonl").read_text()
    res = _cli(ARGS + ["--steps", "7", "--resume", tmp_path], jax_cache, check=False)
    assert res.returncode == 2 and "--steps was 6, now 7" in res.stderr, res.stderr[-2000:]
    assert (tmp_path / "episodes.jsonl").read_text() == before
    assert json.loads((tmp_path / "config.json").read_text())["steps"] == 6
    # `--resume DIR` alone takes the run's own flags (not the quick default's) and adds nothing.
    _cli(["--resume", tmp_path], jax_cache)
    assert (tmp_path / "episodes.jsonl").read_text() == before
    cfg = json.loads((tmp_path / "config.json").read_text())
    assert (cfg["steps"], cfg["scenes"], cfg["methods"]) == (6, 2, ["rmp", "direct"])
    # A folder that holds no run (a typo, say) is refused instead of starting a new run there.
    res = _cli(["--resume", tmp_path / "no_such_run"], jax_cache, check=False)
    assert res.returncode == 2 and "holds no sim_eval run" in res.stderr
    assert not (tmp_path / "no_such_run").exists()
    # The library refuses too.
    with pytest.raises(ValueError, match=r"--steps was 6, now 7"):
        run_study(EvalConfig.from_flags(**{**FLAGS, "steps": 7}, resume=tmp_path), progress=False)


def test_out_refuses_a_folder_that_holds_a_run(tiny_run, tmp_path, jax_cache):
    """--out on a finished (or started) run: refused, naming --resume and another folder."""
    _copy_run(tiny_run, tmp_path)
    files = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    res = _cli(ARGS + ["--samples", "4", "--out", tmp_path], jax_cache, check=False)
    assert res.returncode == 2, res.stderr[-2000:]
    assert f"--resume {tmp_path}" in res.stderr and "another folder" in res.stderr
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == files  # nothing touched
    with pytest.raises(ConfigError, match="--resume"):
        run_study(EvalConfig.from_flags(scenes=2, out=tmp_path), progress=False)
    # A started run (episodes, no config yet) is a run too.
    (tmp_path / "config.json").unlink()
    with pytest.raises(ValueError, match="already holds a run"):
        run_study(EvalConfig.from_flags(scenes=2, out=tmp_path), progress=False)
    assert {p.name for p in tmp_path.iterdir()} == set(files) - {"config.json"}


def test_recall_by_hand():
    # Five trials: collision ratios and successes.
    ratios = [0.0, 0.04, 0.05, 0.25, 0.6]
    success = [True, False, True, True, False]
    r = recall_at(ratios, (0, 5, 10, 20, 30, 50))
    assert r == {"recall@0": 0.2, "recall@5": 0.6, "recall@10": 0.6, "recall@20": 0.6,
                 "recall@30": 0.8, "recall@50": 0.8}  # fmt: skip
    s = recall_at(ratios, (0, 5, 30, 50), success)
    assert s == {"recall@0": 0.2, "recall@5": 0.4, "recall@30": 0.6, "recall@50": 0.6}
    rows = [{"collision_ratio": c, "success": ok, "final_distance": 0.1, "nan_count": 0}
            for c, ok in zip(ratios, success)]  # fmt: skip
    summ = summarize_method(rows)
    assert summ["success_rate"] == pytest.approx(0.6)
    assert summ["collision_ratio_median"] == pytest.approx(0.05)
    assert summ["collision_ratio_mean"] == pytest.approx(np.mean(ratios))


@pytest.mark.parametrize("extra", [["--no-perception"], []])
def test_perturbed_world_runs(tmp_path, jax_cache, extra):
    """The C MuJoCo world (free 3D objects, perturbed physics), perceived or with noisy poses."""
    _cli(["--scenes", "1", "--num-objects", "2", "--steps", "3", "--methods", "direct",
          "--world", "perturbed", "--out", tmp_path] + extra, jax_cache)  # fmt: skip
    (row,) = [json.loads(x) for x in _lines(tmp_path)]
    assert row["world"] == "perturbed" and row["steps"] == 3 and "tipped" in row
    assert row["world_resets"] == 0 and row["diverged"] is False
    assert np.all(np.isfinite(row["robot_path"]))
    assert json.loads((tmp_path / "summary.json").read_text())["direct"]["diverged"] == 0


@pytest.mark.parametrize(
    "kw",
    [
        {"methods": ("rmpc", "teleport")},
        {"methods": ()},
        {"samples": 0},
        {"perception": True},
        {"shaping": -0.5},
        {"shaping": float("nan")},
        {"batch": -1},
        {"robot": "hovercraft"},
        {"pose_approach": True},
        {"part": (2, 2)},
        {"backend": "gpu"},
        {"steps": "soon"},
        {"search": "mppi"},
        {"search": "sample", "iterations": 3},
        {"search": "sample", "elites": 4},
        {"iterations": 0},
        {"elites": 33},
        {"true_yaw": True},
        {"world": "perturbed", "perception": False, "true_yaw": True},
        {"pose_noise": False},
        {"world": "perturbed", "pose_noise": False},
        {"variants": 0},
        {"variants": 2, "variation": 1.0},
        {"quantile": 0.25},
        {"variants": 2, "quantile": 1.5},
        {"table_friction": "square"},
        {"disturbance": -1.0},
        {"disturbance": float("nan")},
        {"robot": "rccar", "escape_after": -1},
        {"escape_after": 50},  # the pusher has no pose approach
        {"robot": "rccar", "search": "cem", "escape_after": 50},
        {"robot": "rccar", "pose_approach": False, "escape_after": 50},
        {"lookahead_substeps": 0},
    ],
)
def test_bad_config_is_a_value_error(kw):
    with pytest.raises(ValueError, match="--"):
        EvalConfig.from_flags(**kw)


def test_config_defaults_and_planner_settings():
    assert EvalConfig.from_flags(world="perturbed").world.perception
    assert not EvalConfig.from_flags(world="perturbed", perception=False).world.perception
    quick, full = EvalConfig.from_flags(), EvalConfig.from_flags(scenes=500)
    q, f = quick.planner, full.planner
    assert (quick.world.quick, q.samples, q.horizon, quick.world.single_template) == (True, 32, 40, True)
    assert (full.world.quick, f.samples, f.horizon, full.world.single_template) == (False, 32, 40, False)
    assert (f.search, f.iterations, f.elites, f.backend) == ("cem", 3, None, "auto")
    assert EvalConfig.from_flags(search="sample").planner.iterations == 1
    # The car's own study settings (rmpc_jax.planners.defaults.STUDY); flags override them.
    car = EvalConfig.from_flags(robot="rccar", scenes=10)
    c = car.planner
    assert (c.samples, c.horizon, c.search, c.iterations, c.disturbance) == (
        16, 24, "sample", 1, 1.0)  # fmt: skip
    assert EvalConfig.from_flags(robot="rccar", search="cem").planner.iterations == 3
    assert EvalConfig.from_flags(robot="rccar", samples=8, disturbance=2.0).planner.samples == 8
    with pytest.raises(ConfigError, match="--robot: unknown 'tank'"):
        EvalConfig.from_flags(robot="tank")
    assert not quick.world.perception
    assert quick.planner.pose_approach is None  # the robot's default (make_planner's)
    assert EvalConfig.from_flags(robot="rccar", pose_approach=False).planner.pose_approach is False
    cfg = EvalConfig.from_flags(shaping=2, backend="mjx")
    rmpc = planner_config("rmpc", cfg)
    assert (rmpc["shaping"], rmpc["search"], rmpc["iterations"]) == (2.0, "cem", 3)
    assert "elites" not in rmpc and "backend" not in rmpc
    assert rmpc["disturbance"] == STUDY["pusher"].disturbance == 2.0
    assert planner_config("rmpc", EvalConfig.from_flags(disturbance=3.0))["disturbance"] == 3.0
    assert "disturbance" not in planner_config("mpc", EvalConfig.from_flags(disturbance=3.0))
    assert planner_config("rmpc", EvalConfig.from_flags(elites=5))["elites"] == 5
    # The escape: the car's study setting for the "sample" search; 0 (off) is passed too.
    assert rmpc["escape_after"] == cfg.planner.escape_after == 0
    assert STUDY["rccar"].escape_after > 0
    off = planner_config("rmpc", EvalConfig.from_flags(robot="rccar", escape_after=0))
    assert off["escape_after"] == 0
    assert EvalConfig.from_flags(robot="rccar", search="cem").planner.escape_after == 0
    assert EvalConfig.from_flags(robot="rccar").planner.escape_after == STUDY["rccar"].escape_after
    on = planner_config("rmpc", EvalConfig.from_flags(robot="rccar", escape_after=7, backend="c"))
    assert on["escape_after"] == 7
    assert "escape_after" not in planner_config("rmp", EvalConfig.from_flags(robot="rccar", escape_after=7))
    robust = planner_config("rmpc", EvalConfig.from_flags(variants=4, quantile=0.25))
    assert (robust["variants"], robust["variation"], robust["quantile"]) == (4, 0.3, 0.25)
    assert "variants" not in rmpc
    plain = planner_config("rmpc", EvalConfig.from_flags(search="sample"))
    assert plain["search"] == "sample" and "iterations" not in plain
    assert "shaping" not in planner_config("mpc", cfg) and "search" not in planner_config("mpc", cfg)
    assert planner_config("open_loop", cfg, 80) == {"samples": 32, "steps": 80}
    assert planner_config("open_loop", EvalConfig.from_flags(steps=120, backend="mjx")) == {"samples": 32, "steps": 120}
    c = EvalConfig.from_flags(backend="c")
    assert all(planner_config(m, c)["backend"] == "c" for m in ("rmpc", "mpc", "open_loop"))
    assert planner_config("direct", c) == {}
    # The look-ahead's substeps: passed to the methods with a look-ahead, absent by default.
    assert all("lookahead_substeps" not in planner_config(m, c) for m in ("rmpc", "mpc", "open_loop"))
    three = EvalConfig.from_flags(backend="c", lookahead_substeps=3)
    assert all(planner_config(m, three)["lookahead_substeps"] == 3
               for m in ("rmpc", "mpc", "open_loop"))  # fmt: skip
    assert planner_config("rmp", three) == planner_config("direct", three) == {}
    # "auto": C MuJoCo where JAX runs on the CPU (as in this suite), MJX on accelerators.
    auto = "c" if jax.default_backend() == "cpu" else "mjx"
    assert resolve_backend("auto") == auto and resolve_backend("mjx") == "mjx"
    assert planner_config("mpc", EvalConfig.from_flags()).get("backend", "mjx") == auto


def test_saved_configs_without_the_search_flags_resume_as_plain_rmpc(tmp_path):
    """A config.json written before --search existed ran plain RMPC: resuming keeps it so."""
    old = {"samples": 32, "horizon": 15, "backend": "mjx", "methods": ["rmpc"]}
    flags = saved_flags(old)
    assert (flags["search"], flags["iterations"], flags["elites"]) == ("sample", 1, None)
    store.check_resume(old, EvalConfig.from_flags(**{**flags, "methods": ("rmpc",)}).to_json(), tmp_path)
    with pytest.raises(ValueError, match="--search was 'sample', now 'cem'"):
        store.check_resume(old, EvalConfig.from_flags(samples=32, horizon=15, backend="mjx").to_json(), tmp_path)


def test_runs_resume_only_with_their_lookahead_substeps(tmp_path):
    """A config.json written before --lookahead-substeps imagined at the world's timestep."""
    old = {k: v for k, v in EvalConfig.from_flags(backend="c").to_json().items() if k != "lookahead_substeps"}
    flags = saved_flags(old)
    assert flags["lookahead_substeps"] is None
    store.check_resume(old, EvalConfig.from_flags(**{**flags, "methods": tuple(old["methods"])}).to_json(),
                       tmp_path)  # fmt: skip
    with pytest.raises(ValueError, match="--lookahead-substeps was None, now 3"):
        store.check_resume(old, EvalConfig.from_flags(backend="c", lookahead_substeps=3).to_json(), tmp_path)


def test_saved_configs_without_the_disturbance_resume_with_the_papers_reward(tmp_path):
    """A config.json written before --disturbance existed scored with w = 1 (the paper's)."""
    assert STUDY["pusher"].disturbance != 1.0  # the study's default differs, so the legacy value matters
    old = {k: v for k, v in EvalConfig.from_flags(backend="mjx").to_json().items() if k != "disturbance"}
    flags = saved_flags(old)
    assert flags["disturbance"] == 1.0
    store.check_resume(old, EvalConfig.from_flags(**{**flags, "methods": tuple(old["methods"])}).to_json(),
                       tmp_path)  # fmt: skip
    with pytest.raises(ValueError, match="--disturbance was 1.0, now 2.0"):
        store.check_resume(old, EvalConfig.from_flags(backend="mjx").to_json(), tmp_path)


def test_perturbed_runs_of_another_world_version_are_not_resumed(tmp_path):
    """Version 1 slid every object at the floor's friction; 2 stepped a world on after success."""
    new = EvalConfig.from_flags(world="perturbed", backend="mjx").to_json()
    assert new["world_version"] == WORLD_VERSION == 3
    store.check_resume(dict(new), new, tmp_path)
    old = {k: v for k, v in new.items() if k != "world_version"}
    with pytest.raises(ValueError, match=r"records the perturbed-world version 1; this code's is 3 "):
        store.check_resume(old, new, tmp_path)
    with pytest.raises(ValueError, match=r"records the perturbed-world version 2; this code's is 3 "):
        store.check_resume({**new, "world_version": 2}, new, tmp_path)
    ideal = EvalConfig.from_flags(backend="mjx").to_json()  # the ideal world is not the free world
    store.check_resume({k: v for k, v in ideal.items() if k != "world_version"}, ideal, tmp_path)
    flags = saved_flags(old)
    assert "world_version" not in flags and (flags["true_yaw"], flags["pose_noise"]) == (False, True)


def test_perception_ablation_observations():
    """--no-pose-noise observes the true state; --true-yaw the perceived position, true yaw."""
    c = compile_scene(random_scene(3, num_objects=2))
    exact = PerturbedWorld(c, np.random.default_rng(0), 5, noise=False)
    obs = exact.reset()
    np.testing.assert_array_equal(np.asarray(obs.qpos), exact.planar_qpos().astype(np.float32))
    noisy = PerturbedWorld(c, np.random.default_rng(0), 5).reset()
    assert np.max(np.abs(np.asarray(noisy.qpos) - np.asarray(obs.qpos))) > 1e-4
    oq = c.object_qpos
    seen = {}
    for true_yaw in (False, True):
        world = PerturbedWorld(c, np.random.default_rng(1), 5)
        o = world.reset()
        seen[true_yaw] = np.asarray(perception_hook(c, np.random.default_rng(2), true_yaw)(world, o).qpos)
    truth = exact.planar_qpos()
    np.testing.assert_array_equal(seen[True][oq[:, :2]], seen[False][oq[:, :2]])  # same perception
    np.testing.assert_allclose(seen[True][oq[:, 2]], truth[oq[:, 2]], atol=1e-6)
    assert np.max(np.abs(seen[False][oq[:, 2]] - truth[oq[:, 2]])) > 1e-4  # perceived yaw differs


def test_a_planner_that_does_not_observe_is_not_perceived(tmp_path, monkeypatch):
    """A planner that never reads its observation (open_loop) is not perceived.

    Its perturbed episode is the same perceived or not, and the study renders nothing for it
    (the rendering is most of a perturbed baseline's time).
    """
    import rmpc_jax.loop.perception as perception
    from rmpc_jax.loop import run_host_episodes, stack_params
    from rmpc_jax.planners import make_planner, scene_params

    c = compile_scene(random_scene(4, num_objects=2))
    cfg = EvalConfig.from_flags(world="perturbed", methods=("open_loop",), steps=5)
    planners = {m: make_planner(c, m, **planner_config(m, cfg, 5)) for m in METHODS}
    assert [m for m, p in planners.items() if not p.observes] == ["open_loop"]
    blind = planners["open_loop"]
    step = jax.jit(jax.vmap(blind.step))
    keys, params = jax.random.PRNGKey(0)[None], stack_params([scene_params(c)])
    logs = []
    for perceived in (True, False):
        rng = np.random.default_rng([0, 4])
        world = PerturbedWorld(c, rng, blind.spec.substeps)
        hooks = [perception_hook(c, rng)] if perceived else None
        logs.append(run_host_episodes(blind, [world], 5, keys, params, step_fn=step, on_step=hooks))
    assert np.ptp(np.asarray(logs[0].qpos)[0, :, 0]) > 1e-3  # the robot moved
    jax.tree_util.tree_map(np.testing.assert_array_equal, logs[0], logs[1])

    calls = {"n": 0}

    def counted(*args, **kw):
        hook = perception_hook(*args, **kw)

        def on_step(world, obs):
            calls["n"] += 1
            return hook(world, obs)

        return on_step

    monkeypatch.setattr(perception, "perception_hook", counted)
    run_study(EvalConfig.from_flags(scenes=1, num_objects=2, steps=3, methods=("open_loop", "direct"),
                         world="perturbed", out=tmp_path), progress=False)  # fmt: skip
    rows = {r["method"]: r for r in map(json.loads, _lines(tmp_path))}
    assert rows.keys() == {"open_loop", "direct"} and calls["n"] == rows["direct"]["steps"] > 0


def test_bad_arguments_exit_with_a_usage_error(jax_cache):
    cases = ((["--methods", "rmpc,teleport"], "unknown 'teleport'"),
             (["--samples", "0"], "--samples: must be >= 1"),
             (["--perception"], "--perception needs --world perturbed"),
             (["--shaping", "nan"], "--shaping: must be >= 0"))  # fmt: skip
    # Side by side: each process is mostly a Python start and imports.
    procs = [subprocess.Popen([sys.executable, "-m", "experiments.sim_eval", *args], cwd=ROOT,
                              env=_env(jax_cache), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for args, _ in cases]  # fmt: skip
    for (args, says), proc in zip(cases, procs):
        _, err = proc.communicate(timeout=900)
        assert proc.returncode == 2 and says in err, (args, err[-1000:])


def test_a_resume_of_one_method_summarizes_every_method_of_the_folder(tiny_run, tmp_path, jax_cache):
    """A study split over runs (--methods) ends with one summary of all its methods."""
    _copy_run(tiny_run, tmp_path)
    res = _cli(["--resume", tmp_path, "--methods", "direct"], jax_cache)
    assert _episodes(tmp_path) == _episodes(tiny_run)  # nothing ran again
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert list(summary) == ["direct", "rmp"]  # this run's method, then the folder's others
    assert summary == json.loads((tiny_run / "summary.json").read_text())
    assert [line.split()[0] for line in res.stdout.splitlines()[-2:]] == ["direct", "rmp"]


def test_assign_units_is_balanced_and_deterministic():
    units = [("rmpc", "a", 193), ("rmpc", "b", 151), ("rmpc", "c", 7), ("rmp", "a", 193)]
    owner = assign_units(units, 2)
    assert owner == assign_units(units, 2)
    # The two biggest units go to different parts; every part gets work.
    assert owner[0] != owner[3] and set(owner) == {0, 1}
    assert assign_units(units, 1) == [0, 0, 0, 0]


def test_workers_give_the_same_episodes_as_one_process(tiny_run, tmp_path, jax_cache):
    """--workers 2: two processes split the units, append to one file, same episodes."""
    _cli(ARGS + ["--workers", "2", "--out", tmp_path], jax_cache)
    assert _episodes(tmp_path) == _episodes(tiny_run)  # every field but wall_s, exactly
    assert (tmp_path / "worker0.log").exists() and (tmp_path / "worker1.log").exists()
    assert json.loads((tmp_path / "summary.json").read_text()).keys() == {"rmp", "direct"}
    # Resumed with rmp's unit done: the workers share what is left (runner.units_left).
    part = tmp_path / "resumed"
    _copy_run(tmp_path, part, ("scenes.json", "config.json"))
    done = [x for x in _lines(tmp_path) if json.loads(x)["method"] == "rmp"]
    (part / "episodes.jsonl").write_text("\n".join(done) + "\n")
    _cli(["--resume", part, "--workers", "2"], jax_cache)
    assert _episodes(part) == _episodes(tiny_run)


def test_sigkill_at_a_random_point_then_resume(tiny_run, tmp_path, jax_cache):
    """Kill a run (SIGKILL) once it has written a row; the resumed run equals an uninterrupted one.

    The killed process compiles without the shared cache, so that it is still running (its
    first unit's episodes, its second unit compiling, or the summary: it ends ~3 s after its
    first row, measured on the 2-core CPU) when the kill comes, within 1 s of that row.
    """
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "experiments.sim_eval", *ARGS, "--out", str(out)],
                            cwd=ROOT, env=_env(None), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)  # fmt: skip
    episodes = out / "episodes.jsonl"
    deadline = time.monotonic() + 900
    try:
        while not (episodes.exists() and b"\n" in episodes.read_bytes()):
            assert proc.poll() is None, f"sim_eval ended (status {proc.returncode}) before any row"
            assert time.monotonic() < deadline, "no row within 15 minutes"
            time.sleep(0.02)
        delay = random.uniform(0.0, 1.0)
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == -signal.SIGKILL, f"the run ended by itself {delay:.2f} s after its first row"
    _cli(["--resume", out], jax_cache)
    assert _episodes(out) == _episodes(tiny_run), f"killed {delay:.2f} s after the first row"


def test_ideal_world_resumed_batches_as_the_uninterrupted_run(tmp_path, jax_cache):
    """The ideal world, --batch 0, resumed with one scene left: same compiled batch, same episodes.

    One scene alone would be a batch of one: a different program, whose floats differ in
    the last bits from the batch of two (``direct``'s final_distance of scene 1 did, measured
    on CPU; the host world's episodes are the same at both sizes, so this runs the ideal one).
    """
    args = [*SMALL, "--methods", "direct", "--batch", "0"]
    whole = tmp_path / "whole"
    _cli(args + ["--out", whole], jax_cache)
    rows = [json.loads(x) for x in _lines(whole)]
    assert sorted((r["scene"], r["method"], r["world"]) for r in rows) == [
        (0, "direct", "ideal"), (1, "direct", "ideal")]  # fmt: skip
    for r in rows:
        assert ROW_KEYS <= set(r) and "tipped" not in r
        assert len(r["robot_path"]) == r["steps"] + 1 and 1 <= r["steps"] <= 6
    part = tmp_path / "part"
    _copy_run(whole, part, ("scenes.json", "config.json"))
    done = [x for x in _lines(whole) if json.loads(x)["scene"] == 0]
    (part / "episodes.jsonl").write_text("\n".join(done) + "\n")
    _cli(args + ["--resume", part], jax_cache)
    assert _episodes(part) == _episodes(whole)
    # A third scene would make the unit's batch 3: its first two episodes were made at 2.
    files = {p.name: p.read_bytes() for p in part.iterdir()}
    res = _cli(args + ["--scenes", "3", "--resume", part], jax_cache, check=False)
    assert res.returncode == 2, res.stderr[-2000:]
    assert re.search(r"the unit direct / pusher/\S+ of .*config.json ran its rows at \(T, batch\) "
                     r"\(6, 2\); this run would run it at \(6, 3\)", res.stderr), res.stderr[-2000:]  # fmt: skip
    assert {p.name: p.read_bytes() for p in part.iterdir() if p.name in files} == files
    assert unit_batch_size(2, 0, 1) == 2 and unit_batch_size(5, 2, 1) == 2
    assert unit_batch_size(3, 0, 2) == 4 and unit_batch_size(1, 4, 2) == 2


def test_runs_with_other_planner_keys_are_not_resumed(tmp_path):
    check_planner_keys({"planner_keys": PLANNER_KEYS, "methods": ["mpc"]}, tmp_path)
    check_planner_keys({"methods": list(METHODS)}, tmp_path)  # an older run, keys agree
    check_planner_keys({"methods": ["rmpc", "rmp"]}, tmp_path)
    with pytest.raises(ConfigError, match="place in --methods mpc"):
        check_planner_keys({"methods": ["mpc"]}, tmp_path)  # mpc drew with index 0, now 2
    with pytest.raises(ConfigError, match="new --out"):
        check_planner_keys({"planner_keys": "something else", "methods": list(METHODS)}, tmp_path)


def test_perturbed_world_batched_matches_one_by_one(tmp_path, jax_cache):
    """Batched host episodes (one planner call for S worlds) equal the per-scene loop.

    With ``--batch 2`` the third scene's chunk is padded to two planner rows, for which
    no world is simulated (run_host_episodes).
    """
    base = ["--scenes", "3", "--single-template", "--num-objects", "2", "--steps", "3",
            "--methods", "direct", "--world", "perturbed", "--no-perception"]  # fmt: skip
    paths = {}
    for b in (1, 2):  # one scene per call; two scenes, then one scene and a padding row
        _cli(base + ["--batch", str(b), "--out", tmp_path / str(b)], jax_cache)
        paths[b] = {s: r for (s, _), r in _episodes(tmp_path / str(b)).items()}
    assert set(paths[1]) == set(paths[2]) == {0, 1, 2}
    for s in (0, 1, 2):
        np.testing.assert_allclose(paths[2][s]["robot_path"], paths[1][s]["robot_path"], atol=1e-4)
        np.testing.assert_allclose(paths[2][s]["objects_final"], paths[1][s]["objects_final"], atol=1e-4)


def test_perturbed_world_counts_unstable_resets():
    """C MuJoCo resets an exploding state; the world counts each reset until reset()."""
    from rmpc_jax.loop import PerturbedWorld
    from rmpc_jax.scene import compile_scene, random_scene

    world = PerturbedWorld(compile_scene(random_scene(3, num_objects=2)), np.random.default_rng(0), 5)
    world.reset()
    ctrl = np.zeros(world.model.nu)
    world.step(ctrl)
    assert world.resets == 0
    for n in (1, 2):
        world.data.qvel[:] = 1e12  # an explosion
        world.step(ctrl)
        assert world.resets == n
        assert np.all(np.isfinite(world.planar_qpos()))
    world.reset()
    assert world.resets == 0


def test_cpu_batches_are_capped_below_the_lapack_deadlock_size():
    from rmpc_jax.physics.rollout import cpu_safe_batch

    size = cpu_cap(193, "rmpc", 32, 12, 1)
    assert 1 <= size < 193 and size * 32 <= cpu_safe_batch(12)
    assert cpu_cap(3, "rmpc", 32, 12, 1) == 3  # the quick run is untouched
    assert cpu_cap(193, "direct", 32, 12, 1) == 193  # one rollout per scene
    assert cpu_cap(8, "rmpc", 32, 12, 2) % 2 == 0  # still splits over 2 devices
    # C MuJoCo look-aheads: only the world's S scenes factorize in XLA.
    assert cpu_cap(193, "rmpc", 32, 12, 1, backend="c") == min(193, cpu_safe_batch(12))


def test_resume_refuses_other_code_unless_allowed(tiny_run, tmp_path, jax_cache):
    from rmpc_jax.study import provenance

    code = provenance.code_version()
    saved = json.loads((tiny_run / "config.json").read_text())
    assert saved["code"] == code and saved["code_history"] == []
    _copy_run(tiny_run, tmp_path)
    before = (tmp_path / "episodes.jsonl").read_text()
    other = {**code, "source_sha256": "0" * 64, "commit": "1" * 40}
    (tmp_path / "config.json").write_text(json.dumps({**saved, "code": other}))
    res = _cli(["--resume", tmp_path], jax_cache, check=False)
    assert res.returncode == 2 and "--allow-code-change" in res.stderr, res.stderr[-2000:]
    assert "source_sha256" in res.stderr and "4 episodes" in res.stderr
    assert (tmp_path / "episodes.jsonl").read_text() == before
    assert json.loads((tmp_path / "config.json").read_text())["code"] == other
    # Allowed (the library's flag is the command line's --allow-code-change): resumed, and
    # config.json says which code made the first 4 episodes.
    run_study(EvalConfig.from_flags(**FLAGS, resume=tmp_path, allow_code_change=True), progress=False)
    cfg = json.loads((tmp_path / "config.json").read_text())
    assert cfg["code"] == code and cfg["code_history"] == [{**other, "until_episode": 4}]
    assert (tmp_path / "episodes.jsonl").read_text() == before


def test_rows_record_what_made_them(tiny_run):
    """T, batch size, host and code fingerprint in every row (the config's code)."""
    import socket

    from rmpc_jax.study import provenance

    rows = [json.loads(x) for x in _lines(tiny_run)]
    code = provenance.fingerprint(json.loads((tiny_run / "config.json").read_text())["code"])
    assert {(r["T"], r["batch"], r["host"], r["code"]) for r in rows} == {
        (6, 1, socket.gethostname(), code)}  # fmt: skip


LOCK_HOLDER = r"""
import sys, time
from rmpc_jax.study import store
with store.run_lock(sys.argv[1], ["another", "driver"]):
    print("held", flush=True)
    time.sleep(120)
"""


def test_two_drivers_on_one_folder_are_refused(tiny_run, tmp_path, jax_cache):
    """A folder held by a running driver: a second one, new or resuming, is refused, untouched."""
    held = tmp_path / "held"
    _copy_run(tiny_run, held)
    fresh = tmp_path / "fresh"
    holders = [subprocess.Popen([sys.executable, "-c", LOCK_HOLDER, str(d)], stdout=subprocess.PIPE,
                                text=True, cwd=ROOT) for d in (held, fresh)]  # fmt: skip
    try:
        assert [h.stdout.readline().strip() for h in holders] == ["held", "held"]
        files = {p.name: p.read_bytes() for p in held.iterdir()}
        res = _cli(["--resume", held], jax_cache, check=False)
        assert res.returncode == 2 and "in use by another sim_eval driver" in res.stderr
        assert f'"pid": {holders[0].pid}' in res.stderr and "another driver" in res.stderr
        assert {p.name: p.read_bytes() for p in held.iterdir()} == files
        with pytest.raises(ConfigError, match="in use by another sim_eval driver"):
            run_study(EvalConfig.from_flags(**FLAGS, out=fresh), progress=False)  # both new, one folder
        assert [p.name for p in fresh.iterdir()] == [".run.lock"]  # no config.json written
    finally:
        for h in holders:
            h.kill()
            h.wait()
