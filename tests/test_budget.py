"""The episode budget: success within T from one study, saturation, and the per-scene default."""

import math

import numpy as np
import pytest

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
    speed = budget.BUDGET_SPEED_FRACTION * s.robot.resolved_params().max_speed
    expect = max(budget.BUDGET_FLOOR, math.ceil(budget.BUDGET_MARGIN * length / (speed * budget.CONTROL_DT)))
    assert budget.auto_steps(s) == expect
    assert budget.auto_steps(s, floor=0) == math.ceil(budget.BUDGET_MARGIN * length / (speed * budget.CONTROL_DT))
    assert budget.auto_steps(s, margin=100.0) > budget.auto_steps(s)  # longer with the margin
    assert np.isclose(budget.CONTROL_DT, 0.1)
    with pytest.raises(ValueError, match="^margin: must be positive"):
        budget.auto_steps(s, margin=0.0)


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

    assert EvalConfig(steps="auto").steps == "auto"
    with pytest.raises(ConfigError, match="^--steps: a number of control steps or 'auto'"):
        EvalConfig(steps="soon")
    with pytest.raises(ConfigError, match="^--steps: must be >= 1"):
        EvalConfig(steps=0)
