"""Strict test configuration shared by the whole suite.

The suite shares one persistent JAX compilation cache, in a temporary folder made for the
run and removed after it: a program that several tests build (the same planner or world
function of one template and shape) compiles once (docs/architecture.md, "Tests").
"""

import pathlib
import shutil
import tempfile

import jax
import numpy as np
import pytest

jax.config.update("jax_numpy_rank_promotion", "raise")
jax.config.update("jax_enable_x64", False)

_CACHE: list[pathlib.Path] = []


def pytest_configure(config):
    folder = pathlib.Path(tempfile.mkdtemp(prefix="rmpc_jax_test_cache_"))
    _CACHE.append(folder)
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)


def pytest_unconfigure(config):
    for folder in _CACHE:
        shutil.rmtree(folder, ignore_errors=True)


@pytest.fixture(autouse=True)
def _fixed_seeds():
    np.random.seed(0)
    yield
