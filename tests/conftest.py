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


def pytest_collection_modifyitems(config, items):
    """Slowest files first (``SLOW_FIRST``); within a file, and otherwise, collected order."""
    rank = {name: i for i, name in enumerate(SLOW_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(SLOW_FIRST)))


@pytest.fixture(autouse=True)
def _fixed_seeds():
    np.random.seed(0)
    yield
