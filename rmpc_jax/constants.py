"""The choices and defaults that the command lines offer, in a module that imports nothing heavy.

Every ``experiments`` command builds its parser from these names alone, so that ``--help``
answers without importing JAX or MuJoCo (tests/test_cli.py). The module that uses a name
(given beside it) re-exports it, so that, for example, :data:`rmpc_jax.planners.METHODS` and
:data:`rmpc_jax.planners.defaults.STUDY` read as before.
"""

from __future__ import annotations

import dataclasses
import pathlib

ASSETS_DIR = pathlib.Path(__file__).resolve().parent.parent / "assets"  # rmpc_jax.library
DEFAULT_WEIGHTS = ASSETS_DIR / "detector" / "pointnet.npz"  # rmpc_jax.perception.detect

# rmpc_jax.scene
HELDOUT_SEED_START = 1_000_000  # scene.random: seeds below are development seeds
TABLE_FRICTIONS = ("axes", "isotropic")  # scene.mjcf: the planar model's table friction
IMPLS = ("jax", "warp")  # scene.compile: MJX physics implementations compile_scene accepts

# The look-ahead's physics
DEFAULT_SUBSTEPS = 5  # rmpc_jax.physics.rollout: physics steps per control step
PHYSICS_BACKENDS = ("mjx", "c", "warp")  # rmpc_jax.physics.backend.BACKENDS

# rmpc_jax.planners
METHODS = ("rmpc", "rmp", "mpc", "open_loop", "direct")
DEFAULT_VARIATION = 0.3  # rmpc_jax.variants: the perturbed world's range (loop.host.PERTURBATION)


@dataclasses.dataclass(frozen=True)
class StudySettings:
    """One robot kind's planner settings in a study (:data:`rmpc_jax.planners.defaults.STUDY`).

    Attributes:
      samples: K, samples per planning step (``rmpc``, ``mpc``, ``open_loop``).
      horizon: H, look-ahead control steps (``rmpc``, ``mpc``).
      search: ``rmpc``'s search over the weights, ``"cem"`` or ``"sample"``.
      iterations: ``rmpc``'s look-aheads per step (1 for ``"sample"``).
      disturbance: ``rmpc``'s weight of the obstacles' motion in the reward (1: the paper's).
      escape_after: ``rmpc``'s escape from a stall at the hand-over, after this many control
        steps (:mod:`rmpc_jax.planners.sample`; 0: off; ``search="sample"`` only).
    """

    samples: int
    horizon: int
    search: str
    iterations: int
    disturbance: float
    escape_after: int = 0


# rmpc_jax.planners.defaults (its docstring says why these values)
STUDY = {
    "pusher": StudySettings(samples=32, horizon=40, search="cem", iterations=3, disturbance=2.0),
    "rccar": StudySettings(samples=16, horizon=24, search="sample", iterations=1, disturbance=1.0,
                           escape_after=50),
}
CEM_ITERATIONS = 3  # rmpc --search cem's look-aheads per step where the robot's table has none

# rmpc_jax.study
DEFAULT_SEED = 0  # bench.throughput: the benches' development scene (rmpc_jax.scene.DEV_SEEDS)
# study.budget: the longest episode a study runs (control steps; 300 s). The committed
# studies' longest budget is 450 (the car's floor), and no held-out scene's auto budget
# passes it; every scene of a template runs its longest budget, so one far-flung scene
# would set them all.
MAX_STEPS = 3000
# study.config
DEFAULT_SCENES = 3  # the quick run: the first held-out scenes of one template
# "auto": the fastest installed (rmpc_jax.physics.backend.fastest_backend): "warp" on a GPU with
# warp-lang, else "c" where JAX runs on the CPU, else "mjx"
STUDY_BACKENDS = ("auto", "mjx", "c", "warp")
CLUSTERS = ("local", "ray")  # who runs a study's episodes (--cluster)
# The least --gpus-per-task but 0. A Ray task is one JAX process given GPU_MEMORY x its share
# of its GPU's memory (rmpc_jax.study.cluster.task_options): at 1/100, 100 processes share a
# GPU, each with 0.9 % of it for XLA (0.7 GB of 80 GB), and a smaller share leaves a process
# no useful room; Ray itself refuses shares below its unit of 1e-4, but only once the tasks
# are submitted, after config.json is written.
MIN_GPU_SHARE = 0.01
# The default --task-timeout: seconds a Ray chunk may go without a row (one batch, its
# compilation included) before the driver cancels it; a batch of the full study takes minutes.
TASK_TIMEOUT = 4 * 3600.0
