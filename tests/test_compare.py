"""Paired comparison of runs (rmpc_jax.analysis.compare, experiments.compare): no JAX compile."""

import gzip
import json
import math
import os
import pathlib
import subprocess
import sys

import pytest
from scipy.stats import binomtest

from rmpc_jax.analysis.compare import ahead_of_all, compare_runs, format_paired, load_runs, paired
from rmpc_jax.analysis.stats import mcnemar_exact, wilcoxon_paired

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _cli(args):
    """Run ``python -m experiments.compare args``, as a user runs it; the finished process."""
    return subprocess.run([sys.executable, "-m", "experiments.compare", *args], cwd=ROOT,
                          env=dict(os.environ, JAX_PLATFORMS="cpu"), capture_output=True, text=True,
                          timeout=300)  # fmt: skip


def _row(seed, method, success, ratio, template="pusher/box/box/box"):
    return {"scene": seed - 1_000_000, "seed": seed, "method": method, "template": template,
            "success": success, "collision_ratio": ratio, "final_distance": 0.0, "nan_count": 0}


def _run(folder, rows, gz=False, **config):
    folder.mkdir(parents=True)
    cfg = {"world": "ideal", "steps": 80, "robot": "pusher", "perception": False,
           "pose_noise": True, "true_yaw": False, "samples": 32, "horizon": 40, **config}
    (folder / "config.json").write_text(json.dumps(cfg))
    text = "".join(json.dumps(r) + "\n" for r in rows)
    if gz:
        with gzip.open(folder / "episodes.jsonl.gz", "wt") as f:
            f.write(text)
    else:
        (folder / "episodes.jsonl").write_text(text)
    return folder


def test_mcnemar_exact_against_the_binomial_closed_form_and_scipy():
    # All 5 discordant scenes one way: p = 2 * 0.5**5.
    assert mcnemar_exact(5, 0) == pytest.approx(2 * 0.5**5)
    assert mcnemar_exact(0, 5) == pytest.approx(0.0625)
    # 3 against 1: p = 2 * (C(4,0) + C(4,1)) / 16 = 0.625.
    assert mcnemar_exact(3, 1) == pytest.approx(0.625)
    assert mcnemar_exact(17, 4) == pytest.approx(binomtest(17, 21, 0.5).pvalue)
    assert mcnemar_exact(0, 0) == 1.0
    with pytest.raises(ValueError, match="only_a"):
        mcnemar_exact(-1, 2)
    with pytest.raises(ValueError, match="only_b"):
        mcnemar_exact(1, 2.5)


def test_wilcoxon_paired_against_the_exact_null_distribution():
    # Differences +1, +2, +3 (ranks 1, 2, 3, all positive; the zero pair is left out): the
    # statistic min(W+, W-) = 0 has exact two-sided p = 2 / 2**3 = 0.25.
    assert wilcoxon_paired([1.0, 2.0, 3.0, 0.5], [0.0, 0.0, 0.0, 0.5]) == pytest.approx(0.25)
    assert wilcoxon_paired([0.1, 0.2], [0.1, 0.2]) == 1.0
    with pytest.raises(ValueError, match="a, b: paired values need one shape"):
        wilcoxon_paired([0.1, 0.2], [0.1])


def test_paired_counts_recall_and_p_by_hand():
    # Four scenes. The reference solves all four, collision-free except seed 3 (4 %).
    # "b" solves seeds 0 and 1 only, seed 1 with 8 % collision; seed 4 is b's alone.
    ref = [_row(1_000_000 + i, "rmpc", True, 0.04 if i == 3 else 0.0) for i in range(4)]
    b = [_row(1_000_000, "b", True, 0.0), _row(1_000_001, "b", True, 0.08),
         _row(1_000_002, "b", False, 0.0), _row(1_000_003, "b", False, 0.0),
         _row(1_000_004, "b", True, 0.0)]
    res = paired(ref + b)
    assert list(res["methods"]) == ["rmpc", "b"]  # the reference first
    e = res["methods"]["b"]
    assert e["scenes"] == 4  # seed 4 has no reference episode
    assert (e["success"], e["success_ref"], e["only_ref"], e["only_method"]) == (2, 4, 2, 0)
    assert e["p"] == pytest.approx(0.5)
    # Successful recall on the 4 shared scenes.
    assert (e["recall_ref@0"], e["recall_ref@5"], e["recall_ref@10"]) == (0.75, 1.0, 1.0)
    assert (e["recall@0"], e["recall@5"], e["recall@10"]) == (0.25, 0.25, 0.5)
    # recall@0 indicators: ref (1,1,1,0), b (1,0,0,0): discordant 2 / 0.
    assert e["p@0"] == pytest.approx(0.5)
    # recall@10: ref (1,1,1,1), b (1,1,0,0): 2 / 0.
    assert e["p@10"] == pytest.approx(0.5)
    assert e["collision_mean"] == pytest.approx(0.02)
    assert e["collision_mean_ref"] == pytest.approx(0.01)
    # Collision differences ref - b: 0, -0.08, 0, +0.04 -> ranks 2 (negative), 1 (positive):
    # W = 1 of 2 pairs, exact two-sided p = 1.
    assert e["p_collision"] == pytest.approx(1.0)
    # recall@5: ref (1,1,1,1), b (1,0,0,0): 3 / 0, p = 2 / 8.
    assert e["p@5"] == pytest.approx(0.25)
    # Both solve seeds 0 and 1: ref 0 and 0, b 0 and 0.08.
    assert (e["both_solved"], e["collided_both_ref"], e["collided_both"]) == (2, 0, 1)
    assert e["collision_both_ref"] == 0.0 and e["collision_both"] == pytest.approx(0.04)
    # Higher on every recall and lower on collision, but with 2-3 discordant scenes no
    # p < 0.01: ahead on success and recall only at a looser level.
    v = ahead_of_all(res)
    assert v == {"success": False, "recall@0": False, "recall@5": False, "recall@10": False,
                 "collision": True, "collision_both": True}
    assert all(ahead_of_all(res, alpha=0.6).values())
    assert not ahead_of_all(res, alpha=0.4)["recall@0"] and ahead_of_all(res, alpha=0.4)["recall@5"]
    table = format_paired(res)
    assert "| b | 4 | 2/4 = 50.0% |" in table and "| 2 / 0 |" in table
    assert "| 2 scenes: 0.000% (0) / 4.000% (1) | — |" in table  # rows without wall_s: no time
    assert math.isnan(e["wall"]) and math.isnan(e["wall_ref"])


def test_time_per_episode_is_the_mean_wall_time_on_the_shared_scenes():
    ref = [{**_row(1_000_000 + i, "rmpc", True, 0.0), "wall_s": 10.0 * (i + 1)} for i in range(3)]
    b = [{**_row(1_000_000 + i, "b", False, 0.0), "wall_s": 1.0} for i in range(2)]  # no seed 2
    e = paired(ref + b)["methods"]["b"]
    assert (e["wall"], e["wall_ref"]) == (1.0, 15.0)  # the reference on seeds 0 and 1 only
    assert paired(ref + b)["methods"]["rmpc"]["wall"] == 20.0
    assert "| 1.0 s |" in format_paired(paired(ref + b))


def test_collision_on_the_scenes_both_solve():
    """Lower overall is not lower where both succeed; no scene solved together is no verdict."""
    # ref solves 0-9, collision-free but seed 0 (10 %); "r" solves 0-4 collision-free.
    ref = [_row(1_000_000 + i, "rmpc", True, 0.1 if i == 0 else 0.0) for i in range(10)]
    r = [_row(1_000_000 + i, "r", i < 5, 0.0 if i < 5 else 0.5) for i in range(10)]
    res = paired(ref + r)
    e = res["methods"]["r"]
    assert e["collision_mean_ref"] < e["collision_mean"]  # 1 % against 25 % overall ...
    assert e["collision_both_ref"] == pytest.approx(0.02) and e["collision_both"] == 0.0  # ... 2 % against 0
    v = ahead_of_all(res)
    assert v["collision"] is True and v["collision_both"] is False
    # A method that solves nothing the reference solves: no scene to compare on.
    none = [_row(1_000_000 + i, "n", False, 0.0) for i in range(10)]
    e = paired(ref + none)["methods"]["n"]
    assert e["both_solved"] == 0 and math.isnan(e["collision_both"])
    assert ahead_of_all(paired(ref + none))["collision_both"] is False
    assert "| none |" in format_paired(paired(ref + none))


def test_ahead_of_all_is_false_without_another_method_or_when_one_ties():
    ref = [_row(1_000_000 + i, "rmpc", True, 0.0) for i in range(12)]
    assert not any(ahead_of_all(paired(ref)).values())
    tie = [_row(1_000_000 + i, "t", True, 0.0) for i in range(12)]
    weak = [_row(1_000_000 + i, "w", False, 0.0) for i in range(12)]
    v = ahead_of_all(paired(ref + tie + weak))
    assert v["success"] is False and v["recall@0"] is False
    assert ahead_of_all(paired(ref + weak))["success"] is True  # 12 / 0: p = 4.9e-4


def test_paired_rejects_duplicates_and_a_missing_reference():
    rows = [_row(1_000_000, "rmpc", True, 0.0), _row(1_000_000, "rmpc", False, 0.0)]
    with pytest.raises(ValueError, match="two episodes of seed 1000000"):
        paired(rows)
    with pytest.raises(ValueError, match="reference: no episode of 'rmpc'"):
        paired([_row(1_000_000, "direct", True, 0.0)])


def test_load_runs_pools_runs_of_one_world(tmp_path):
    a = _run(tmp_path / "a", [_row(1_000_000, "rmpc", True, 0.0)], disturbance=2.0, search="cem",
             iterations=3)
    b = _run(tmp_path / "b", [_row(1_000_000, "mpc", False, 0.0)], gz=True, horizon=15)
    rows, methods = load_runs([a, b])
    assert sorted(r["method"] for r in rows) == ["mpc", "rmpc"]
    assert methods["rmpc"]["disturbance"] == 2.0
    assert methods["mpc"] == {"run": str(b), "samples": 32, "horizon": 15, "backend": "auto",
                              "table_friction": "axes"}  # only the flags mpc uses
    # A config without "disturbance" or "search" ran the paper's reward and single draw
    # (store.LEGACY_FLAGS).
    c = _run(tmp_path / "c", [_row(1_000_000, "rmpc", True, 0.0)])
    _, methods = load_runs([a, c], [None, "old"])
    assert methods["rmpc[old]"]["disturbance"] == 1.0 and methods["rmpc[old]"]["search"] == "sample"
    assert methods["rmpc"]["search"] == "cem" and methods["rmpc"]["iterations"] == 3


def test_labels_tell_two_runs_of_one_method_apart(tmp_path):
    a = _run(tmp_path / "a", [_row(1_000_000 + i, "rmpc", True, 0.0) for i in range(3)])
    b = _run(tmp_path / "b", [_row(1_000_000 + i, "rmpc", i == 0, 0.0) for i in range(3)])
    rows, methods = load_runs([a, b], ["new", None])
    assert set(methods) == {"rmpc[new]", "rmpc"}
    with pytest.raises(ValueError, match="labels: 1 for 2 runs"):
        load_runs([a, b], ["new"])
    text = compare_runs([f"new={a}", f"old={b}"], reference="rmpc[new]").text
    assert "| rmpc[old] | 3 | 1/3 = 33.3% |" in text


def test_load_runs_skips_a_torn_last_line_without_changing_the_file(tmp_path):
    a = _run(tmp_path / "a", [_row(1_000_000, "rmpc", True, 0.0)])
    path = a / "episodes.jsonl"
    with open(path, "a") as f:
        f.write('{"scene": 1, "se')
    size = path.stat().st_size
    rows, _ = load_runs([a])
    assert len(rows) == 1 and path.stat().st_size == size


def test_load_runs_refuses_runs_that_would_mix_worlds_or_methods(tmp_path):
    a = _run(tmp_path / "a", [_row(1_000_000, "rmpc", True, 0.0)])
    b = _run(tmp_path / "b", [_row(1_000_000, "mpc", True, 0.0)], world="perturbed")
    c = _run(tmp_path / "c", [_row(1_000_000, "rmpc", True, 0.0)])
    d = _run(tmp_path / "d", [_row(1_000_000, "mpc", True, 0.0)], steps=300)
    e = _run(tmp_path / "e", [_row(1_000_000, "mpc", True, 0.0, template="pusher/box/box")])
    with pytest.raises(ValueError, match="differ in world 'ideal' against 'perturbed'"):
        load_runs([a, b])
    with pytest.raises(ValueError, match="method 'rmpc' is in both"):
        load_runs([a, c])
    with pytest.raises(ValueError, match="differ in steps 80 against 300"):
        load_runs([a, d])
    with pytest.raises(ValueError, match="seed 1000000 has two templates"):
        load_runs([a, e])
    with pytest.raises(ValueError, match="no sim_eval run"):
        load_runs([tmp_path / "nothing"])
    with pytest.raises(ValueError, match="at least one run"):
        load_runs([])


def test_one_world_means_the_seed_and_index_in_the_perturbed_world(tmp_path):
    """The perturbed world draws from default_rng([seed, scene]); the ideal world draws nothing."""
    def pair(name, world, rmpc=None, mpc=None, **config):
        a = _run(tmp_path / name / "a", rmpc or [_row(1_000_000, "rmpc", True, 0.0)], world=world,
                 perception=world == "perturbed", seed=0, table_friction="axes")  # fmt: skip
        b = _run(tmp_path / name / "b", mpc or [_row(1_000_000, "mpc", True, 0.0)], world=world,
                 perception=world == "perturbed", **{"seed": 0, "table_friction": "axes", **config})  # fmt: skip
        return [a, b]

    # The perturbed world: another seed, or one seed at another scene index, is another world.
    with pytest.raises(ValueError, match=r"runs: .*a and .*b ran in two worlds .*: they differ in seed 0 against 1$"):
        load_runs(pair("p_seed", "perturbed", seed=1))
    moved = [{**_row(1_000_000, "mpc", True, 0.0), "scene": 7}]
    with pytest.raises(ValueError, match=r"ran seed 1000000 as scene 0 and 7: the perturbed world draws"):
        load_runs(pair("p_index", "perturbed", mpc=moved))
    # ... while the table friction is the look-ahead's only: a planner setting.
    _, methods = load_runs(pair("p_friction", "perturbed", table_friction="isotropic"))
    assert methods["mpc"]["table_friction"] == "isotropic" and methods["rmpc"]["table_friction"] == "axes"
    # The ideal world: the table friction is the world's; the seed and the index draw only the
    # planner keys, and a seed that differs is shown with the methods.
    with pytest.raises(ValueError, match="differ in table_friction 'axes' against 'isotropic'"):
        load_runs(pair("i_friction", "ideal", table_friction="isotropic"))
    _, methods = load_runs(pair("i_seed", "ideal", mpc=moved, seed=1))
    assert (methods["rmpc"]["seed"], methods["mpc"]["seed"]) == (0, 1)
    _, methods = load_runs(pair("i_same", "ideal"))
    assert "seed" not in methods["mpc"]  # one seed: as before


def test_one_world_means_one_budget_rule_and_runs_need_scene_seeds(tmp_path):
    rule = "max(floor, ceil(5 * L / (v_max * 0.1 s))); floor: pusher 80, rccar 450"
    a = _run(tmp_path / "a", [_row(1_000_000, "rmpc", True, 0.0)], steps="auto", budget_rule=rule)
    b = _run(tmp_path / "b", [_row(1_000_000, "mpc", True, 0.0)], steps="auto")  # the legacy rule
    c = _run(tmp_path / "c", [_row(1_000_000, "mpc", True, 0.0)], steps="auto", budget_rule=rule)
    with pytest.raises(ValueError, match=r"differ in budget_rule 'max\(floor.*' against 'max\(80, ceil\(4"):
        load_runs([a, b])
    assert sorted(load_runs([a, c])[1]) == ["mpc", "rmpc"]
    # A --scenes-file run's episodes have no scene seed: all would pair as one scene.
    f = _run(tmp_path / "f", [{**_row(1_000_000 + i, "rmpc", True, 0.0), "seed": None, "scene": i}
                              for i in range(2)])  # fmt: skip
    with pytest.raises(ValueError, match=r"f has episodes without a scene seed \(a --scenes-file run\)"):
        load_runs([f])


def test_cli_writes_the_table_json_and_figures(tmp_path):
    ref = [_row(1_000_000 + i, "rmpc", True, 0.0) for i in range(12)]
    base = [_row(1_000_000 + i, "direct", i < 2, 0.1) for i in range(12)]
    a = _run(tmp_path / "a", ref)
    b = _run(tmp_path / "b", base, gz=True)
    out = tmp_path / "out"
    res = _cli([str(a), str(b), "--out", str(out)])
    assert res.returncode == 0, res.stderr[-3000:]
    printed = res.stdout
    assert "| direct | 12 | 2/12 = 16.7% |" in printed
    assert ("rmpc ahead of every other method: success yes, recall@0 yes, recall@5 yes, recall@10 yes, "
            "collision yes, collision_both yes") in printed
    doc = json.loads((out / "compare.json").read_text())
    assert doc["methods"]["direct"]["only_ref"] == 10
    assert math.isclose(doc["methods"]["direct"]["p"], 2 * 0.5**10)
    assert doc["ahead"]["success"] is True and doc["planners"]["direct"]["run"] == str(b)
    assert (out / "compare.md").read_text().startswith("| method |")
    assert (out / "recall_collision_success.png").stat().st_size > 0


@pytest.mark.parametrize("argv, message", [
    (["--reference", "nope"], "reference: no episode of 'nope'"),
    (["--alpha", "0"], "--alpha: must be in"),
])
def test_cli_usage_errors_name_the_flag(tmp_path, argv, message):
    a = _run(tmp_path / "a", [_row(1_000_000, "rmpc", True, 0.0)])
    res = _cli([str(a), *argv])
    assert res.returncode == 2
    assert message in res.stderr


def test_strata_split_the_comparison_by_the_scenes_straight_push(tmp_path):
    """Within each stratum of scenes.json (obstacle / clear) a paired table of its own."""
    from rmpc_jax.analysis.compare import compare_runs, strata_of
    from rmpc_jax.scene import Scene
    from rmpc_jax.scene.geometry import straight_push_blocked

    def scene(can_y):  # a box pushed 0.6 m along x; the can on the line (0) or beside it
        return {"version": 1, "workspace": {"x": [-1.0, 1.0], "y": [-1.0, 1.0]},
                "robot": {"kind": "pusher", "x": -0.3, "y": 0.0, "yaw": 0.0},
                "objects": [{"category": "cracker_box", "x": 0.0, "y": 0.0, "yaw": 0.0},
                            {"category": "tomato_soup_can", "x": 0.3, "y": can_y, "yaw": 0.0}],
                "target": 0, "goal": {"x": 0.6, "y": 0.0, "tolerance": 0.05}}  # fmt: skip

    scenes = [scene(0.0), scene(0.5), scene(0.02), scene(-0.5)]  # obstacle, clear, obstacle, clear
    assert [straight_push_blocked(Scene.from_dict(s)) for s in scenes] == [True, False, True, False]
    a = [{**_row(1_000_000 + i, "rmpc", ok, 0.0), "steps": 10 + i} for i, ok in enumerate([True, True, False, True])]
    b = [{**_row(1_000_000 + i, "rmp", ok, 0.0), "steps": 20 + i} for i, ok in enumerate([False, True, False, True])]
    runs = [_run(tmp_path / "a", a), _run(tmp_path / "b", b)]
    for run in runs:
        (run / "scenes.json").write_text(json.dumps(scenes))
    assert strata_of(runs) == {1_000_000: "obstacle", 1_000_001: "clear", 1_000_002: "obstacle",
                               1_000_003: "clear"}  # fmt: skip
    c = compare_runs([str(r) for r in runs], by_stratum=True)
    obstacle, clear = c.strata["obstacle"]["methods"]["rmp"], c.strata["clear"]["methods"]["rmp"]
    assert (obstacle["scenes"], obstacle["success_ref"], obstacle["success"]) == (2, 1, 0)
    assert (clear["scenes"], clear["success_ref"], clear["success"]) == (2, 2, 2)
    assert (clear["steps_both_ref"], clear["steps_both"]) == (12.0, 22.0)  # seeds 1 and 3
    assert math.isnan(obstacle["steps_both"])  # none solved together
    assert "Stratum 'obstacle'" in c.text and "Stratum 'clear'" in c.text
    assert compare_runs([str(r) for r in runs]).strata == {}
    (runs[1] / "scenes.json").unlink()
    with pytest.raises(ValueError, match="--strata: .* has no scenes.json"):
        compare_runs([str(r) for r in runs], by_stratum=True)
