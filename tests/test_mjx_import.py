"""MJX's import notice: kept off stdout and stderr, quoted where Warp is asked for."""

import ast
import importlib.util
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_importing_mjx_prints_nothing():
    code = "from rmpc_jax.mjx_import import load_mjx, import_notice; load_mjx(); print(import_notice())"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    notice = res.stdout.strip()
    assert res.stderr == "" and res.stdout.count("\n") <= 1  # only the printed notice
    if importlib.util.find_spec("warp") is None:
        assert "Failed to import warp" in notice  # kept, not shown


def _module_level_imports(tree: ast.Module):
    """The import statements that run when the module is imported (not those inside functions)."""
    todo = list(tree.body)
    while todo:
        node = todo.pop()
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        elif not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            todo.extend(ast.iter_child_nodes(node))


def test_mjx_is_imported_through_mjx_import_only():
    # Whichever module imported mujoco.mjx first would print its notice to stdout: at import
    # time only rmpc_jax.mjx_import may do it (function-level imports run after it).
    offenders = []
    files = [*sorted((ROOT / "rmpc_jax").rglob("*.py")), *sorted((ROOT / "experiments").glob("*.py"))]
    for path in files:
        if path.name == "mjx_import.py":
            continue
        for node in _module_level_imports(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                hit = any(a.name.startswith("mujoco.mjx") for a in node.names)
            else:
                mod = node.module or ""
                hit = mod.startswith("mujoco.mjx") or (mod == "mujoco" and any(a.name == "mjx" for a in node.names))
            if hit:
                offenders.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert offenders == []


def test_the_bench_timers_import_quietly():
    # rmpc_jax.bench.throughput imported MJX itself, before anything else had: the notice went to stdout.
    res = subprocess.run([sys.executable, "-c", "import rmpc_jax.bench.throughput"], capture_output=True,
                         text=True, timeout=300, cwd=ROOT)  # fmt: skip
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout == "" and "Failed to import" not in res.stderr


@pytest.mark.skipif(importlib.util.find_spec("warp") is not None, reason="Warp is installed")
def test_asking_for_warp_without_it_names_the_extra_and_the_notice():
    from rmpc_jax.scene import compile_scene, random_scene

    with pytest.raises(ValueError, match=r"impl: 'warp' is not available .*Failed to import warp"
                                         r".*pip install 'rmpc_jax\[warp\]'"):  # fmt: skip
        compile_scene(random_scene(0, num_objects=1), impl="warp")
