"""MJX's import notice: kept off stdout and stderr, quoted where Warp is asked for."""

import importlib.util
import subprocess
import sys

import pytest


def test_importing_mjx_prints_nothing():
    code = "from rmpc_jax.mjx_import import load_mjx, import_notice; load_mjx(); print(import_notice())"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    notice = res.stdout.strip()
    assert res.stderr == "" and res.stdout.count("\n") <= 1  # only the printed notice
    if importlib.util.find_spec("warp") is None:
        assert "Failed to import warp" in notice  # kept, not shown


@pytest.mark.skipif(importlib.util.find_spec("warp") is not None, reason="Warp is installed")
def test_asking_for_warp_without_it_names_the_extra_and_the_notice():
    from rmpc_jax.scene import compile_scene, random_scene

    with pytest.raises(ValueError, match=r"impl: 'warp' is not available .*Failed to import warp"
                                         r".*pip install 'rmpc_jax\[warp\]'"):  # fmt: skip
        compile_scene(random_scene(0, num_objects=1), impl="warp")
