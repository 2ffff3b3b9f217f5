"""Strict test configuration shared by the whole suite.

``RMPC_JAX_COMPILE_REPORT=1`` adds a line to the summary: the seconds JAX spent tracing,
lowering and compiling (XLA) during the run, from ``jax.monitoring``'s duration events, to
set against the suite's wall time (docs/architecture.md, "Tests").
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


def pytest_terminal_summary(terminalreporter):
    """The compile-time line of ``RMPC_JAX_COMPILE_REPORT=1``."""
    if not os.environ.get("RMPC_JAX_COMPILE_REPORT"):
        return
    wall = time.perf_counter() - _start
    parts = ", ".join(f"{k} {_compile_s[k]:.0f} s" for k in ("trace", "lower", "xla"))
    total = sum(_compile_s.values())
    terminalreporter.write_line(
        f"JAX compilation in this process: {total:.0f} s of {wall:.0f} s wall ({parts})"
    )


@pytest.fixture(autouse=True)
def _fixed_seeds():
    np.random.seed(0)
    yield
