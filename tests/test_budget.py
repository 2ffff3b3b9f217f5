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
