"""Strict test configuration shared by the whole suite.

``RMPC_JAX_COMPILE_REPORT=1`` adds a line to the summary: the seconds JAX spent tracing,
lowering and compiling (XLA) during the run, from ``jax.monitoring``'s duration events,
summed over the pytest-xdist workers (``make test`` runs two), to set against the suite's
wall time (docs/architecture.md, "Tests"). Processes that the tests start are not counted.
"""

import os
import time
from collections import defaultdict

import jax
import numpy as np
import pytest

jax.config.update("jax_numpy_rank_promotion", "raise")
jax.config.update("jax_enable_x64", False)

_COMPILE_EVENTS = {
    "/jax/core/compile/jaxpr_trace_duration": "trace",
    "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower",
    "/jax/core/compile/backend_compile_duration": "xla",
}
_compile_s: dict[str, float] = defaultdict(float)
_start = time.perf_counter()


def _on_duration(event: str, duration: float, **kwargs) -> None:
    if event in _COMPILE_EVENTS:
        _compile_s[_COMPILE_EVENTS[event]] += duration


if os.environ.get("RMPC_JAX_COMPILE_REPORT"):
    jax.monitoring.register_event_duration_secs_listener(_on_duration)


def pytest_sessionfinish(session):
    """In a pytest-xdist worker: hand this process's compile seconds to the controller."""
    workeroutput = getattr(session.config, "workeroutput", None)
    if workeroutput is not None:
        workeroutput["jax_compile_s"] = dict(_compile_s)


def pytest_testnodedown(node, error):
    """In the pytest-xdist controller: add a finished worker's compile seconds."""
    for k, v in getattr(node, "workeroutput", {}).get("jax_compile_s", {}).items():
        _compile_s[k] += v


def pytest_terminal_summary(terminalreporter):
    """The compile-time line of ``RMPC_JAX_COMPILE_REPORT=1`` (summed over xdist workers)."""
    if not os.environ.get("RMPC_JAX_COMPILE_REPORT"):
        return
    wall = time.perf_counter() - _start
    parts = ", ".join(f"{k} {_compile_s[k]:.0f} s" for k in ("trace", "lower", "xla"))
    total = sum(_compile_s.values())
    terminalreporter.write_line(
        f"JAX compilation in the pytest processes: {total:.0f} s ({parts}); {wall:.0f} s wall"
    )


# The order in which ``make test``'s pytest-xdist processes are handed the test files
# (``--dist loadfile --no-loadscope-reorder``): the slowest first, so that the two processes
# end at about the same time (longest-processing-time-first scheduling); the other files
# follow in their collected order. The slowest files of a clean-clone run (commit
# ``64eee43``, docs/architecture.md "Tests"), slowest first. A scheduling hint only: every
# file runs whatever this says.
SLOW_FIRST = (
    "test_rccar.py", "test_planners.py", "test_sim_eval.py", "test_rmpc_search.py",
    "test_c_backend.py", "test_sharding.py", "test_rmp.py", "test_loop.py", "test_scene.py",
    "test_escape.py", "test_cluster_chaos.py", "test_cluster.py", "test_reference.py", "test_robust.py",
)  # fmt: skip


# The two tiers. ``make test-fast`` (``-m "not slow"``) runs the unit and contract tests for
# the edit-test loop; ``make test`` (CI) runs every test. ``slow`` marks what the fast tier
# leaves to ``make test``: the files of studies and their stores' subprocess runs, closed-loop
# episodes, two-device and Ray runs, the C look-ahead against MJX (SLOW_FILES), and the tests
# of other files that run a closed loop, a long look-ahead or a training (SLOW_TESTS, by name,
# ``name[param]`` for one parameter), chosen by their ``--durations`` on the 2-core machine; a
# contract kept fast where a twin covers it. A test file may mark its own ``@pytest.mark.slow``.
SLOW_FILES = (
    "test_bench.py", "test_c_backend.py", "test_c_backend_car.py", "test_cluster.py",
    "test_cluster_chaos.py", "test_escape.py", "test_loop.py", "test_rccar.py", "test_render.py",
    "test_rmpc_search.py", "test_sharding.py", "test_sim_eval.py",
)  # fmt: skip
SLOW_TESTS = {
    "test_budget.py": ("test_cut_episode_is_the_episode_of_the_shorter_budget",),
    "test_divergence.py": ("test_the_mjx_episode_diverges_at_its_non_finite_state",),
    "test_perception.py": ("test_tiny_training_lowers_the_loss",),
    "test_planners.py": (
        "test_contract[open_loop]", "test_contract[mpc]", "test_closed_loop_methods_reach_the_goal",
        "test_open_loop_runs_and_makes_progress", "test_direct_pushes_through_an_obstacle_on_the_line",
        "test_rmpc_goes_round_an_obstacle_on_the_line", "test_rmp_reaches_an_off_axis_goal",
    ),
    "test_rmp.py": (  # test_vmap_over_scenes_and_weights_without_recompiling stays fast
        "test_vmap_over_1024_weights_matches_loop", "test_empty_obstacles_equal_far_obstacles",
        "test_stage_distance_moves_only_the_cars_approach",
    ),
    "test_push_plan.py": ("test_the_planner_pushes_toward_the_aim_and_keeps_the_true_goal",),
    "test_via.py": ("test_the_push_plan_gives_a_car_its_via_and_compiles_once", "test_a_pusher_gets_no_via"),
    "test_reeds_shepp.py": (
        "test_car_approach_drives_the_first_segment_of_the_chosen_path",
        "test_car_plan_over_the_shortest_words_chooses_as_over_all",
    ),
    "test_robust.py": (
        "test_lookahead_in_variants_is_each_variants_lookahead",
        "test_robust_planner_with_equal_variants_is_plain_rmpc",
    ),
    "test_scene.py": (
        "test_mjx_matches_c_mujoco_while_pushing",
        "test_isotropic_table_friction_in_mjx_matches_c_mujoco",
        "test_pruned_lookahead_model_against_c_mujoco",
        "test_no_recompile_across_scenes_of_one_template",  # its random-scene twin stays fast
    ),
}  # fmt: skip


def _is_slow(item) -> bool:
    names = SLOW_TESTS.get(item.path.name, ())
    return item.path.name in SLOW_FILES or item.originalname in names or item.name in names


@pytest.hookimpl(tryfirst=True)  # before ``-m`` deselects by the marks
def pytest_collection_modifyitems(config, items):
    """Mark ``SLOW_FILES`` and ``SLOW_TESTS`` slow; order the slowest files first (``SLOW_FIRST``).

    Within a file, and otherwise, the collected order.
    """
    for item in items:
        if _is_slow(item):
            item.add_marker(pytest.mark.slow)
    rank = {name: i for i, name in enumerate(SLOW_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(SLOW_FIRST)))


@pytest.fixture(autouse=True)
def _fixed_seeds():
    np.random.seed(0)
    yield
