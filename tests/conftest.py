"""Strict test configuration shared by the whole suite."""

import jax
import numpy as np
import pytest

jax.config.update("jax_numpy_rank_promotion", "raise")
jax.config.update("jax_enable_x64", False)


@pytest.fixture(autouse=True)
def _fixed_seeds():
    np.random.seed(0)
    yield
