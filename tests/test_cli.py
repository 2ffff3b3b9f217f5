"""Every ``experiments`` command answers ``--help`` without importing JAX, MuJoCo or the library's heavy modules.

Each command builds its parser from :mod:`rmpc_jax.constants` (plain values) and imports the
study, physics and perception modules only once its flags are parsed, so that ``--help`` and
usage errors come at once, whatever the machine's load.
"""

import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
COMMANDS = sorted(p.stem for p in (ROOT / "experiments").glob("*.py") if p.stem != "__init__")
# What --help must not import: the numerical stack, tqdm and the library's modules that load them.
HEAVY = ("numpy", "tqdm", "jax", "jaxlib", "mujoco", "scipy", "matplotlib", "sklearn", "trimesh", "optax",
         "rmpc_jax.scene", "rmpc_jax.planners", "rmpc_jax.physics", "rmpc_jax.study.config",
         "rmpc_jax.analysis", "rmpc_jax.bench", "rmpc_jax.perception")  # fmt: skip

_HELP = """
import runpy, sys
sys.argv = ["python -m experiments.{name}", "--help"]
try:
    runpy.run_module("experiments.{name}", run_name="__main__", alter_sys=True)
except SystemExit as e:
    code = e.code
else:
    code = "returned"
heavy = [m for m in {heavy!r} if m in sys.modules]
print("EXIT", code, "HEAVY", ",".join(heavy) or "-", file=sys.stderr)
"""


def test_every_command_is_listed():
    assert {"sim_eval", "compare", "bench", "strata", "recompose_eval", "render_episode",
            "field_profile", "motion_field", "plan_timing", "planar_estimate",
            "train_detector"} <= set(COMMANDS)  # fmt: skip
    assert "reference_rmpc" not in COMMANDS  # the shim is gone: rmpc_jax.reference


@pytest.mark.parametrize("name", COMMANDS)
def test_help_imports_nothing_heavy(name):
    res = subprocess.run([sys.executable, "-c", _HELP.format(name=name, heavy=HEAVY)],
                         capture_output=True, text=True, cwd=ROOT, timeout=120)  # fmt: skip
    last = res.stderr.strip().splitlines()[-1] if res.stderr.strip() else ""
    assert last == "EXIT 0 HEAVY -", (last, res.stderr[-2000:])
    assert res.stdout.startswith("usage: "), res.stdout[:300]
    assert "--help" in res.stdout and "Failed to import" not in res.stdout


def test_a_usage_error_needs_no_jax_either():
    # A bad choice is refused by argparse before the study's modules are imported.
    code = _HELP.format(name="sim_eval", heavy=HEAVY).replace('"--help"', '"--world", "moon"')
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         timeout=120)  # fmt: skip
    assert "invalid choice: 'moon'" in res.stderr
    assert res.stderr.strip().splitlines()[-1] == "EXIT 2 HEAVY -", res.stderr[-2000:]


def test_the_parsers_read_the_library_s_values():
    # The light constants are the library's own names, not copies (rmpc_jax.constants).
    from rmpc_jax import constants, library, planners, variants
    from rmpc_jax.bench import throughput
    from rmpc_jax.perception import detect
    from rmpc_jax.physics import backend, rollout
    from rmpc_jax.planners import defaults
    from rmpc_jax.scene import compile as scene_compile
    from rmpc_jax.scene import mjcf, random
    from rmpc_jax.study import budget, config

    assert planners.METHODS is constants.METHODS
    assert defaults.STUDY is constants.STUDY and defaults.CEM_ITERATIONS == constants.CEM_ITERATIONS
    assert mjcf.TABLE_FRICTIONS is constants.TABLE_FRICTIONS
    assert scene_compile.IMPLS is constants.IMPLS
    assert random.HELDOUT_SEED_START == constants.HELDOUT_SEED_START
    assert backend.BACKENDS is constants.PHYSICS_BACKENDS
    assert config.BACKENDS is constants.STUDY_BACKENDS and config.CLUSTERS is constants.CLUSTERS
    assert budget.MAX_STEPS == constants.MAX_STEPS
    assert throughput.DEFAULT_SEED == constants.DEFAULT_SEED
    assert rollout.DEFAULT_SUBSTEPS == constants.DEFAULT_SUBSTEPS
    assert variants.DEFAULT_VARIATION == constants.DEFAULT_VARIATION
    assert detect.DEFAULT_WEIGHTS == constants.DEFAULT_WEIGHTS
    assert library.ASSETS_DIR == constants.ASSETS_DIR and constants.DEFAULT_WEIGHTS.is_file()
