"""The evaluation command: output schema, resume without loss or duplicates, recall."""

import json

import numpy as np
import pytest

from experiments import sim_eval
from rmpc_jax.metrics import recall_at, summarize_method

ROW_KEYS = {
    "scene", "seed", "method", "world", "template", "num_objects", "success", "steps",
    "collision_events", "collision_ratio", "final_distance", "nan_count", "wall_s",
    "robot_path", "target_path", "objects_final", "order",
}
ARGS = ["--scenes", "2", "--num-objects", "2", "--steps", "6", "--methods", "rmp,direct"]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval")
    sim_eval.main(ARGS + ["--out", str(out)])
    return out


def test_outputs_and_schema(tiny_run):
    lines = (tiny_run / "episodes.jsonl").read_text().splitlines()
    rows = [json.loads(x) for x in lines]
    assert len(rows) == 4
    assert {(r["scene"], r["method"]) for r in rows} == {(s, m) for s in (0, 1) for m in ("rmp", "direct")}
    for r in rows:
        assert ROW_KEYS <= set(r)
        assert 1 <= r["steps"] <= 6
        assert r["collision_ratio"] == pytest.approx(r["collision_events"] / r["steps"])
        assert len(r["robot_path"]) == r["steps"] + 1
    summary = json.loads((tiny_run / "summary.json").read_text())
    assert set(summary) == {"rmp", "direct"}
    for s in summary.values():
        assert s["trials"] == 2
        for k in (0, 5, 10, 20, 30, 50):
            assert 0.0 <= s[f"success_recall@{k}"] <= s[f"all_recall@{k}"] <= 1.0
    assert (tiny_run / "summary.csv").read_text().startswith("method,trials,success_rate")
    for png in ("recall_collision.png", "recall_collision_success.png", "trajectories.png"):
        assert (tiny_run / png).stat().st_size > 1000
    scenes = json.loads((tiny_run / "scenes.json").read_text())
    assert len(scenes) == 2 and scenes[0]["version"] == 1


def test_resume_after_interruption_loses_and_duplicates_nothing(tiny_run, tmp_path):
    full = (tiny_run / "episodes.jsonl").read_text().splitlines()
    # An interrupted run: the first three episodes finished, the fourth was cut mid-write.
    for name in ("scenes.json", "config.json"):
        (tmp_path / name).write_text((tiny_run / name).read_text())
    (tmp_path / "episodes.jsonl").write_text("\n".join(full[:3]) + "\n" + full[3][:25])
    sim_eval.main(ARGS + ["--resume", str(tmp_path)])
    rows = [json.loads(x) for x in (tmp_path / "episodes.jsonl").read_text().splitlines()]
    keys = [(r["scene"], r["method"]) for r in rows]
    assert len(keys) == len(set(keys)) == 4
    assert (tmp_path / "episodes.jsonl").read_text().splitlines()[:3] == full[:3]
    # Resuming a finished run adds nothing.
    sim_eval.main(ARGS + ["--resume", str(tmp_path)])
    assert len((tmp_path / "episodes.jsonl").read_text().splitlines()) == 4


def test_resume_refuses_different_flags(tiny_run, tmp_path):
    for name in ("scenes.json", "config.json", "episodes.jsonl"):
        (tmp_path / name).write_text((tiny_run / name).read_text())
    before = (tmp_path / "episodes.jsonl").read_text()
    with pytest.raises(SystemExit, match=r"--steps was 6, now 7"):
        sim_eval.main(ARGS + ["--steps", "7", "--resume", str(tmp_path)])
    assert (tmp_path / "episodes.jsonl").read_text() == before
    assert json.loads((tmp_path / "config.json").read_text())["steps"] == 6
    # `--resume DIR` alone takes the run's own flags (not the quick default's) and adds nothing.
    sim_eval.main(["--resume", str(tmp_path)])
    assert (tmp_path / "episodes.jsonl").read_text() == before
    cfg = json.loads((tmp_path / "config.json").read_text())
    assert (cfg["steps"], cfg["scenes"], cfg["methods"]) == (6, 2, ["rmp", "direct"])
    # A folder that holds no run (a typo, say) is refused instead of starting a new run there.
    with pytest.raises(SystemExit):
        sim_eval.parse_args(["--resume", str(tmp_path / "no_such_run")])
    assert not (tmp_path / "no_such_run").exists()


def test_recall_by_hand():
    # Five trials: collision ratios and successes.
    ratios = [0.0, 0.04, 0.05, 0.25, 0.6]
    success = [True, False, True, True, False]
    r = recall_at(ratios, (0, 5, 10, 20, 30, 50))
    assert r == {"recall@0": 0.2, "recall@5": 0.6, "recall@10": 0.6, "recall@20": 0.6,
                 "recall@30": 0.8, "recall@50": 0.8}
    s = recall_at(ratios, (0, 5, 30, 50), success)
    assert s == {"recall@0": 0.2, "recall@5": 0.4, "recall@30": 0.6, "recall@50": 0.6}
    rows = [{"collision_ratio": c, "success": ok, "final_distance": 0.1, "nan_count": 0}
            for c, ok in zip(ratios, success)]
    summ = summarize_method(rows)
    assert summ["success_rate"] == pytest.approx(0.6)
    assert summ["collision_ratio_median"] == pytest.approx(0.05)
    assert summ["collision_ratio_mean"] == pytest.approx(np.mean(ratios))


@pytest.mark.parametrize("extra", [["--no-perception"], []])
def test_perturbed_world_runs(tmp_path, extra):
    """The C MuJoCo world (free 3D objects, perturbed physics), perceived or with noisy poses."""
    sim_eval.main(["--scenes", "1", "--num-objects", "2", "--steps", "3", "--methods", "direct",
                   "--world", "perturbed", "--out", str(tmp_path)] + extra)
    (row,) = [json.loads(x) for x in (tmp_path / "episodes.jsonl").read_text().splitlines()]
    assert row["world"] == "perturbed" and row["steps"] == 3 and "tipped" in row
    assert row["world_resets"] == 0
    assert np.all(np.isfinite(row["robot_path"]))


def test_bad_arguments():
    with pytest.raises(SystemExit):
        sim_eval.parse_args(["--methods", "rmpc,teleport"])
    with pytest.raises(SystemExit):
        sim_eval.parse_args(["--samples", "0"])
    with pytest.raises(SystemExit):
        sim_eval.parse_args(["--perception"])
    assert sim_eval.parse_args(["--world", "perturbed"]).perception
    assert not sim_eval.parse_args(["--world", "perturbed", "--no-perception"]).perception
    assert not sim_eval.parse_args([]).perception
    for bad in ("-0.5", "nan"):
        with pytest.raises(SystemExit):
            sim_eval.parse_args(["--shaping", bad])
    args = sim_eval.parse_args(["--shaping", "2"])
    assert sim_eval.planner_config("rmpc", args)["shaping"] == 2.0
    assert "shaping" not in sim_eval.planner_config("mpc", args)


def test_assign_units_is_balanced_and_deterministic():
    units = [("rmpc", "a", 193), ("rmpc", "b", 151), ("rmpc", "c", 7), ("rmp", "a", 193)]
    owner = sim_eval.assign_units(units, 2)
    assert owner == sim_eval.assign_units(units, 2)
    # The two biggest units go to different parts; every part gets work.
    assert owner[0] != owner[3] and set(owner) == {0, 1}
    assert sim_eval.assign_units(units, 1) == [0, 0, 0, 0]


def test_workers_match_a_single_process_run(tiny_run, tmp_path):
    """--workers 2: two processes split the units and append to one file under a lock."""
    sim_eval.main(ARGS + ["--workers", "2", "--out", str(tmp_path)])
    rows = [json.loads(x) for x in (tmp_path / "episodes.jsonl").read_text().splitlines()]
    keys = [(r["scene"], r["method"]) for r in rows]
    assert len(keys) == len(set(keys)) == 4
    ref = {(r["scene"], r["method"]): r for r in
           (json.loads(x) for x in (tiny_run / "episodes.jsonl").read_text().splitlines())}
    for r in rows:
        want = ref[(r["scene"], r["method"])]
        assert r["success"] == want["success"] and r["steps"] == want["steps"]
        np.testing.assert_allclose(r["robot_path"], want["robot_path"], atol=1e-4)
    assert (tmp_path / "worker0.log").exists() and (tmp_path / "worker1.log").exists()
    assert json.loads((tmp_path / "summary.json").read_text()).keys() == {"rmp", "direct"}


def test_perturbed_world_batched_matches_one_by_one(tmp_path):
    """Batched host episodes (one planner call for S worlds) equal the per-scene loop."""
    base = ["--scenes", "2", "--single-template", "--num-objects", "2", "--steps", "3",
            "--methods", "direct", "--world", "perturbed", "--no-perception"]
    paths = {}
    for b in (1, 0):  # one scene per call; the whole template (both scenes) in one call
        sim_eval.main(base + ["--batch", str(b), "--out", str(tmp_path / str(b))])
        rows = [json.loads(x) for x in (tmp_path / str(b) / "episodes.jsonl").read_text().splitlines()]
        paths[b] = {r["scene"]: r for r in rows}
    assert set(paths[1]) == set(paths[0]) == {0, 1}
    for s in (0, 1):
        np.testing.assert_allclose(paths[0][s]["robot_path"], paths[1][s]["robot_path"], atol=1e-4)
        np.testing.assert_allclose(paths[0][s]["objects_final"], paths[1][s]["objects_final"], atol=1e-4)


def test_perturbed_world_counts_unstable_resets():
    """C MuJoCo resets an exploding state; the world counts each reset until reset()."""
    from rmpc_jax.scene import compile_scene, random_scene
    from rmpc_jax.worlds import PerturbedWorld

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
    import argparse

    from rmpc_jax.rollout import cpu_safe_batch

    a = argparse.Namespace(samples=32)
    size = sim_eval._cpu_cap(193, "rmpc", a, 12, 1)
    assert 1 <= size < 193 and size * 32 <= cpu_safe_batch(12)
    assert sim_eval._cpu_cap(3, "rmpc", a, 12, 1) == 3  # the quick run is untouched
    assert sim_eval._cpu_cap(193, "direct", a, 12, 1) == 193  # one rollout per scene
    assert sim_eval._cpu_cap(8, "rmpc", a, 12, 2) % 2 == 0  # still splits over 2 devices
