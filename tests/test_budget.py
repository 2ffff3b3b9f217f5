"""The episode budget: success within T from one study, saturation, and the per-scene default."""

import math

import numpy as np
import pytest

from rmpc_jax.robots import Pusher, RcCar
from rmpc_jax.scene import random_scene
from rmpc_jax.study import budget


def _rows():
    # rmpc: successes at steps 10, 50, 120 and one failure; direct: one success at 200.
    rows = [{"method": "rmpc", "success": True, "steps": s} for s in (10, 50, 120)]
    rows.append({"method": "rmpc", "success": False, "steps": 300})
    rows += [{"method": "direct", "success": s == 200, "steps": s} for s in (200, 300, 300, 300)]
    return rows


def test_success_by_steps_counts_successes_within_each_budget():
    grid = [10, 49, 50, 119, 120, 199, 200, 300]
    c = budget.success_by_steps(_rows(), grid)
    assert c["rmpc"] == [0.25, 0.25, 0.5, 0.5, 0.75, 0.75, 0.75, 0.75]
    assert c["direct"] == [0.0] * 6 + [0.25, 0.25]
    # A failure that ran the whole budget never counts, whatever its steps.
    assert budget.success_by_steps([{"method": "m", "success": False, "steps": 5}], [300]) == {"m": [0.0]}


def test_saturation_is_where_no_method_still_gains():
    grid = [10, 49, 50, 119, 120, 199, 200, 300]
    c = budget.success_by_steps(_rows(), grid)
    assert budget.saturation_steps(c, grid, 0.0) == 200  # direct still gains at 200
    assert budget.saturation_steps({"rmpc": c["rmpc"]}, grid, 0.0) == 120
    assert budget.saturation_steps(c, grid, 0.3) == 50  # from 50 on every gain is 0.25 at most


def test_auto_steps_follows_the_path_length():
    s = random_scene(0, num_objects=3)
    t = s.objects[s.target]
    length = math.hypot(t.x - s.robot.x, t.y - s.robot.y) + math.hypot(s.goal.x - t.x, s.goal.y - t.y)
    path = length / (s.robot.resolved_params().max_speed * 0.1)
    assert np.isclose(budget.path_steps(s), path)
    assert s.robot.kind == "pusher" and Pusher.BUDGET_FLOOR == 80
    expect = max(80, math.ceil(budget.BUDGET_FACTOR * path))
    assert budget.auto_steps(s) == expect
    assert budget.auto_steps(s, floor=0) == math.ceil(budget.BUDGET_FACTOR * path)
    assert budget.auto_steps(s, factor=100.0) == math.ceil(100 * path) > budget.auto_steps(s)
    assert np.isclose(budget.CONTROL_DT, 0.1)
    with pytest.raises(ValueError, match="^factor: must be positive"):
        budget.auto_steps(s, factor=0.0)
    # The floor is the robot kind's: the car's manoeuvres take longer than its path.
    car = random_scene(0, num_objects=3, robot="rccar")
    assert RcCar.BUDGET_FLOOR == 450
    assert budget.auto_steps(car) == max(450, math.ceil(budget.BUDGET_FACTOR * budget.path_steps(car)))
    assert budget.auto_steps(car, floor=0) < 450


def test_fit_factor_is_the_least_factor_that_keeps_the_successes():
    steps = np.array([60, 90, 150, 200, 240])
    paths = np.array([30.0, 20.0, 50.0, 40.0, 100.0])
    # Needed factors: 0 (within the floor of 80), 4.5, 3, 5, 2.4.
    assert budget.fit_factor(steps, paths, floor=80) == 5.0
    assert budget.fit_factor(steps, paths, floor=80, coverage=0.8) == 4.5
    assert budget.fit_factor(steps, paths, floor=80, coverage=0.2) == 0.0
    assert budget.fit_factor(steps, paths, floor=300) == 0.0
    # Brute force: the fitted factor keeps the asked share, and a slightly smaller one does not.
    rng = np.random.default_rng(0)
    steps, paths = rng.integers(20, 300, 40), rng.uniform(5, 80, 40)
    for coverage in (0.5, 0.9, 1.0):
        c = budget.fit_factor(steps, paths, floor=80, coverage=coverage)
        def kept(c):
            return np.mean(steps <= np.maximum(80, c * paths))
        assert kept(c) >= coverage and kept(c * 0.999) < coverage
        assert np.mean(steps <= np.maximum(80, np.ceil(c * paths))) >= coverage  # the budget
    for bad, match in (((steps, paths[:3]), "^steps, paths: must be"), (([], []), "^steps, paths"),
                       (([10], [0.0]), "^paths: every path"), ):  # fmt: skip
        with pytest.raises(ValueError, match=match):
            budget.fit_factor(*bad, floor=80)
    with pytest.raises(ValueError, match="^coverage: must lie in"):
        budget.fit_factor([10], [5.0], floor=80, coverage=0.0)


def test_an_auto_run_records_its_budget_rule_and_refuses_another(tmp_path):
    from rmpc_jax.study import store
    from rmpc_jax.study.config import EvalConfig

    assert budget.budget_rule(3.5) == ("max(floor, ceil(3.5 * L / (v_max * 0.1 s))); "
                                       "floor: pusher 80, rccar 450")  # fmt: skip
    assert "budget_rule" not in EvalConfig.from_flags(steps=80).to_json()
    new = EvalConfig.from_flags(steps="auto").to_json()
    assert new["budget_rule"] == budget.budget_rule()
    store.check_resume(dict(new), new, tmp_path)  # the same rule resumes
    other = {**new, "budget_rule": budget.budget_rule(1234)}
    with pytest.raises(ValueError, match=r"records the --steps auto budget rule 'max\(floor, ceil\(1234 "):
        store.check_resume(other, new, tmp_path)
    # A config.json written before budget_rule existed ran the legacy rule.
    legacy = {k: v for k, v in new.items() if k != "budget_rule"}
    store.check_resume(legacy, {**new, "budget_rule": store.LEGACY_BUDGET_RULE}, tmp_path)
    with pytest.raises(ValueError, match=r"records the --steps auto budget rule 'max\(80, ceil\(4 "):
        store.check_resume(legacy, other, tmp_path)
    # A run with a fixed T has no rule to check.
    fixed = EvalConfig.from_flags(steps=80).to_json()
    store.check_resume(fixed, {**fixed, "budget_rule": "anything"}, tmp_path)


def test_plot_success_by_steps_writes_a_png(tmp_path):
    grid = [10, 50, 300]
    budget.plot_success_by_steps(budget.success_by_steps(_rows(), grid), grid, tmp_path / "t.png", 80)
    assert (tmp_path / "t.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cut_episode_is_the_episode_of_the_shorter_budget():
    from rmpc_jax.loop import cut_episode, run_episode
    from rmpc_jax.planners import make_planner
    from rmpc_jax.scene import compile_scene

    c = compile_scene(random_scene(3, num_objects=2))
    planner = make_planner(c, "direct")
    long, short = run_episode(c, planner, T=12), run_episode(c, planner, T=5)
    assert not bool(short.success)  # a budget that ends the episode early
    cut = cut_episode(long, c.arrays.goal, c.arrays.tolerance, c.object_qpos, 5)
    for name in ("success", "steps", "collision_events", "collision_ratio", "final_distance",
                 "nan_count", "diverged"):
        assert np.asarray(getattr(cut, name)) == np.asarray(getattr(short, name)), name
    np.testing.assert_array_equal(np.asarray(cut.qpos), np.asarray(short.qpos))
    with pytest.raises(ValueError, match=r"^end: must lie in \[1, 12\]"):
        cut_episode(long, c.arrays.goal, c.arrays.tolerance, c.object_qpos, 13)


def test_steps_auto_is_a_config_value():
    from rmpc_jax.study.config import ConfigError, EvalConfig

    assert EvalConfig.from_flags(steps="auto").world.steps == "auto"
    with pytest.raises(ConfigError, match="^--steps: a number of control steps or 'auto'"):
        EvalConfig.from_flags(steps="soon")
    with pytest.raises(ConfigError, match="^--steps: must be >= 1"):
        EvalConfig.from_flags(steps=0)
