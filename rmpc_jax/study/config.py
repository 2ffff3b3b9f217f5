"""What a simulation study runs: :class:`EvalConfig`.

:class:`EvalConfig` is three groups: :class:`WorldConfig` (the episodes: scenes, world,
budget, seed), :class:`PlannerConfig` (the methods and their settings) and :class:`RunConfig`
(folder, processes, cluster). Their field names are the ``sim_eval`` flags, and every check
raises a :class:`ConfigError` that names the flag. :data:`PLANNER_KEYS` says how each
episode's planner key is drawn. Its scenes: :mod:`rmpc_jax.study.scenes`; each method's
planner settings: :mod:`rmpc_jax.study.methods`.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import pathlib

from rmpc_jax.constants import CLUSTERS, MIN_GPU_SHARE, TASK_TIMEOUT
from rmpc_jax.constants import STUDY_BACKENDS as BACKENDS
from rmpc_jax.planners import METHODS
from rmpc_jax.planners.defaults import STUDY, planner_defaults
from rmpc_jax.scene.mjcf import TABLE_FRICTIONS
from rmpc_jax.study.budget import CONTROL_DT, MAX_STEPS
from rmpc_jax.variants import DEFAULT_VARIATION

SAMPLED = ("rmpc", "mpc", "open_loop")  # methods that roll out K samples per scene
# How the planner key of an episode is drawn, recorded in config.json. Runs written before
# this entry existed drew with the method's index in their own --methods list instead.
PLANNER_KEYS = "fold_in(PRNGKey(seed), 1000 * scene + METHODS.index(method))"
# --seed lies in [0, SEED_LIMIT): the perturbed world's default_rng([seed, scene]) takes no
# negative seed, and PRNGKey keeps a seed's low 32 bits (JAX without x64), so that seed
# 2**32 would draw the planner keys of seed 0 and -1 those of 2**32 - 1.
SEED_LIMIT = 2**32


# The flat form of a config, in config.json's order: each name is a sim_eval flag
# (--num-objects: num_objects), and so a field of one of EvalConfig's groups, but "quick".
FLAGS = ("scenes", "scenes_file", "scene_seeds", "methods", "seed", "num_objects", "robot",
         "pose_approach", "shaping", "search", "iterations", "elites", "variants", "variation",
         "quantile", "disturbance", "escape_after", "push_plan", "reposition", "tie_break", "samples", "horizon",
         "hold", "lookahead_substeps", "steps", "world", "perception", "true_yaw", "pose_noise", "batch",
         "workers", "part", "cluster", "address", "gpus_per_task", "ship_code", "task_timeout",
         "fail_fast", "devices", "single_template", "prune_pairs", "plan_solver", "table_friction",
         "backend", "out", "resume", "allow_code_change", "quick")  # fmt: skip


class ConfigError(ValueError):
    """A study's flags or input files are wrong; the message names the flag."""


def _fill(obj, name: str, value) -> None:
    """Set a field of a frozen config in its ``__post_init__``."""
    object.__setattr__(obj, name, value)


def _at_least_one(obj, names) -> None:
    for name in names:
        value = getattr(obj, name)
        if value is not None and value != "auto" and value < 1:
            raise ConfigError(f"--{name.replace('_', '-')}: must be >= 1")


def _check_bool(flag: str, value) -> None:
    if not isinstance(value, bool):
        raise ConfigError(f"{flag}: must be True or False, got {value!r}")


@dataclasses.dataclass(frozen=True)
class WorldConfig:
    """The episodes of a study: its scenes, the world they run in, their budget and seed.

    Attributes:
      scenes: number of held-out scenes (or of the first scenes of ``scenes_file`` or
        ``scene_seeds``); None: :data:`~rmpc_jax.constants.DEFAULT_SCENES` for the quick
        run, all of the file or the seeds otherwise.
      scenes_file: a JSON list of version-1 scenes instead of random held-out scenes.
      scene_seeds: the seeds of the random scenes instead of the held-out seeds, in their
        order (development studies draw these from :data:`rmpc_jax.scene.DEV_SEEDS`, e.g.
        by stratum with ``experiments.strata``).
      single_template: keep only held-out scenes of the first scene's template (None: on
        for the quick run).
      seed: the planners' PRNG seed and the perturbed worlds', in ``[0, SEED_LIMIT)``.
      num_objects: objects per random scene, target included.
      robot: robot kind of random scenes; it also picks the planners' study settings
        (:func:`rmpc_jax.planners.defaults.planner_defaults`), for a ``scenes_file`` too.
      steps: T, control steps per episode, or ``"auto"`` (the default): each scene's own
        budget (:func:`rmpc_jax.study.budget.auto_steps`, from its path length and the
        robot kind's floor); at most :data:`~rmpc_jax.study.budget.MAX_STEPS` either way.
      world: ``"ideal"`` (MJX, the planning model) or ``"perturbed"`` (C MuJoCo).
      perception: perturbed world: observe through rendered, recomposed point clouds
        (None: on in the perturbed world).
      true_yaw: perturbed world with perception: the objects' positions from perception,
        their yaw from the world (the perception ablation).
      pose_noise: perturbed world without perception: true poses with 5 mm / 2 deg noise
        (True) or exact (False).
      table_friction: the planar model's table friction, ``"axes"`` or ``"isotropic"``
        (:func:`rmpc_jax.scene.compile_scene`); in the ideal world it is the world's too.
      quick: whether this is the quick run: neither ``scenes``, ``scenes_file`` nor
        ``scene_seeds`` given (derived; kept in ``config.json``).
    """

    scenes: int | None = None
    scenes_file: pathlib.Path | None = None
    scene_seeds: tuple[int, ...] | None = None
    single_template: bool | None = None
    seed: int = 0
    num_objects: int = 3
    robot: str = "pusher"
    steps: int | str = "auto"
    world: str = "ideal"
    perception: bool | None = None
    true_yaw: bool = False
    pose_noise: bool = True
    table_friction: str = "axes"
    quick: bool = dataclasses.field(init=False)

    def __post_init__(self):
        from rmpc_jax.robots import ROBOTS

        quick = self.scenes is None and self.scenes_file is None and self.scene_seeds is None
        _fill(self, "quick", quick)
        if self.scenes_file is not None:
            _fill(self, "scenes_file", pathlib.Path(self.scenes_file))
        if self.scene_seeds is not None:
            _fill(self, "scene_seeds", check_scene_seeds(self.scene_seeds))
            if self.scenes_file is not None:
                raise ConfigError("--scene-seeds: give either it or --scenes-file, not both")
            if isinstance(self.scenes, int) and self.scenes > len(self.scene_seeds):
                raise ConfigError(f"--scenes: {self.scenes} asked for, --scene-seeds gives "
                                  f"{len(self.scene_seeds)}")  # fmt: skip
        if self.single_template is None:
            _fill(self, "single_template", quick)
        if self.perception is None:
            _fill(self, "perception", self.world == "perturbed")
        if self.robot not in ROBOTS:
            raise ConfigError(f"--robot: unknown {self.robot!r}; known: {', '.join(ROBOTS)}")
        if self.robot not in STUDY:
            raise ConfigError(f"--robot: {self.robot!r} has no study settings "
                              "(rmpc_jax.planners.defaults.STUDY)")  # fmt: skip
        if isinstance(self.steps, str) and self.steps != "auto":
            raise ConfigError(f"--steps: a number of control steps or 'auto', got {self.steps!r}")
        _at_least_one(self, ("steps", "num_objects", "scenes"))
        if self.steps != "auto" and self.steps > MAX_STEPS:
            raise ConfigError(f"--steps: at most MAX_STEPS = {MAX_STEPS} control steps "
                              f"({MAX_STEPS * CONTROL_DT:g} s, rmpc_jax.study.budget), got {self.steps}")  # fmt: skip
        if (isinstance(self.seed, bool) or not isinstance(self.seed, int)
                or not 0 <= self.seed < SEED_LIMIT):  # fmt: skip
            raise ConfigError(f"--seed: an integer in [0, 2**32), got {self.seed!r} (the perturbed "
                              "world's default_rng takes no negative seed, PRNGKey 32 bits)")  # fmt: skip
        if self.world not in ("ideal", "perturbed"):
            raise ConfigError(f"--world: unknown {self.world!r}; known: ideal, perturbed")
        if self.perception and self.world != "perturbed":
            raise ConfigError("--perception needs --world perturbed")
        if self.true_yaw and not self.perception:
            raise ConfigError("--true-yaw needs --world perturbed with perception")
        if not self.pose_noise and (self.world != "perturbed" or self.perception):
            raise ConfigError("--no-pose-noise needs --world perturbed --no-perception")
        if self.table_friction not in TABLE_FRICTIONS:
            raise ConfigError(f"--table-friction: unknown {self.table_friction!r}; "
                              f"known: {', '.join(TABLE_FRICTIONS)}")  # fmt: skip


@dataclasses.dataclass(frozen=True)
class PlannerConfig:
    """The methods a study runs and their planners' settings.

    ``None`` fields are the robot kind's study settings, filled in by :class:`EvalConfig`
    from its world's ``robot`` (:func:`rmpc_jax.planners.defaults.planner_defaults`, the
    rule that ``make_planner`` follows too). The fields given are checked here, and once
    filled again (``elites`` against K only then, where K is the robot's).

    Attributes:
      methods: the methods to run, a subset of :data:`rmpc_jax.planners.METHODS`.
      samples: K, samples per planning step (rmpc, mpc, open_loop).
      horizon: H, look-ahead control steps (rmpc, mpc).
      search: rmpc's search over the weights, ``"cem"`` (warm-started cross-entropy
        refinement) or ``"sample"`` (the paper's K independent draws).
      iterations: rmpc ``search="cem"``: look-aheads of K per step (1 for ``"sample"``).
      elites: rmpc ``search="cem"``: the best samples that refit the distribution (None:
        the planner's default, ``max(2, K // 8)``).
      disturbance: rmpc: the look-ahead reward's weight of the obstacles' motion
        (:func:`rmpc_jax.physics.rollout.reward`).
      escape_after: rmpc with ``search="sample"`` and the pose approach: the escape from a
        stall at the hand-over after this many control steps (:mod:`rmpc_jax.planners.sample`;
        0: off).
      shaping: rmpc: scale of the potential-based reward shaping.
      variants: rmpc: G, model variants each sample is imagined in (1: plain; > 1: robust
        RMPC, :mod:`rmpc_jax.variants`).
      variation: robust rmpc: the variants' objects' friction and mass within ``1 +- this``.
      quantile: robust rmpc: score a sample by this quantile of its G returns (None: mean).
      pose_approach: RC car: approach along Reeds-Shepp paths (rmp, rmpc); None: the robot's
        default (on for the car).
      push_plan: rmpc, rmp and mpc push toward the sub-goals of a plan of push legs round
        the obstacles (:mod:`rmpc_jax.planners.push_plan`).
      reposition: with ``push_plan``, a car drives through a via pose where its direct
        approach to the pre-push pose collides or reverses (:mod:`rmpc_jax.rmp.via`).
      tie_break: rmpc with ``search="sample"``: rank samples whose returns tie by how near
        their last look-ahead state is to the pre-push pose (``make(tie_break=True)``; with
        ``push_plan``, the pose of the plan's next push).
      hold: rmpc with ``search="sample"``: keep the last step's winning weights unless a
        sample's return beats theirs by more than this (m; ``make(hold=h)``,
        :mod:`rmpc_jax.planners.sample`); None: off.
      lookahead_substeps: S_L, the look-ahead's physics steps per 0.1 s control step, each
        of ``0.1 s / S_L`` (rmpc, mpc, open_loop; :class:`rmpc_jax.planners.base.Spec`);
        None: the world's 5 of 0.02 s. The worlds keep their own timestep.
      plan_solver: the planning model's solver settings, ``"I,LS,TOL[,norefsafe]"``
        (:meth:`rmpc_jax.scene.compile.PlanSolver.parse`, kept in its canonical form); None
        (and the as-built ``"6,10,1e-8"``, which becomes None): as built. The worlds keep theirs.
      prune_pairs: plan without obstacle-obstacle contact pairs.
      backend: the look-ahead's physics of the sampling planners, ``"mjx"``, ``"c"`` (C
        MuJoCo on a thread pool, :mod:`rmpc_jax.physics.c`), ``"warp"`` (MuJoCo Warp with
        resident data, :mod:`rmpc_jax.physics.warp`: warp-lang, a GPU, ``batch`` 1) or
        ``"auto"`` (the fastest installed: :func:`resolve_backend`, applied and said by
        :func:`rmpc_jax.study.evaluate.run_study` before the config is saved).
    """

    methods: tuple[str, ...] = METHODS
    samples: int | None = None
    horizon: int | None = None
    search: str | None = None
    iterations: int | None = None
    elites: int | None = None
    disturbance: float | None = None
    escape_after: int | None = None
    shaping: float = 0.0
    variants: int = 1
    variation: float = DEFAULT_VARIATION
    quantile: float | None = None
    pose_approach: bool | None = None
    push_plan: bool = False
    reposition: bool = False
    tie_break: bool = False
    hold: float | None = None
    lookahead_substeps: int | None = None
    plan_solver: str | None = None
    prune_pairs: bool = False
    backend: str = "auto"

    def __post_init__(self):
        _fill(self, "methods", tuple(self.methods))
        bad = [m for m in self.methods if m not in METHODS]
        if bad:
            raise ConfigError(f"--methods: unknown {bad[0]!r}; known: {', '.join(METHODS)}")
        if not self.methods:
            raise ConfigError(f"--methods: none given; known: {', '.join(METHODS)}")
        _at_least_one(self, ("samples", "horizon", "iterations", "variants", "lookahead_substeps"))
        if self.search is not None and self.search not in ("sample", "cem"):
            raise ConfigError(f"--search: unknown {self.search!r}; known: sample, cem")
        if self.search == "sample" and (self.iterations not in (None, 1) or self.elites is not None):
            raise ConfigError("--iterations/--elites: only for --search cem (--search sample "
                              "draws K samples once per step)")  # fmt: skip
        if self.elites is not None and self.samples is not None and not 1 <= self.elites <= self.samples:
            raise ConfigError(f"--elites: must be in [1, K = {self.samples}], got {self.elites}")
        if not 0.0 <= self.variation < 1.0:
            raise ConfigError(f"--variation: must be in [0, 1), got {self.variation}")
        if self.quantile is not None and not (0.0 < self.quantile < 1.0 and self.variants > 1):
            raise ConfigError(f"--quantile: must be in (0, 1), with --variants > 1, got {self.quantile}")
        if not self.shaping >= 0.0:
            raise ConfigError("--shaping: must be >= 0")
        if self.disturbance is not None and not self.disturbance >= 0.0:
            raise ConfigError("--disturbance: must be >= 0")
        if self.escape_after is not None and self.escape_after < 0:
            raise ConfigError("--escape-after: must be >= 0 (0: off)")
        if self.escape_after and (self.search not in (None, "sample") or self.pose_approach is False):
            raise ConfigError("--escape-after: only for rmpc with --search sample and the car's "
                              "pose approach")  # fmt: skip
        _check_bool("--push-plan", self.push_plan)
        _check_bool("--reposition", self.reposition)
        if self.reposition and not self.push_plan:
            raise ConfigError("--reposition: only with --push-plan")
        _check_bool("--tie-break", self.tie_break)
        if self.tie_break and self.search not in (None, "sample"):
            raise ConfigError("--tie-break: only for rmpc with --search sample")
        if self.hold is not None:
            if not self.hold >= 0.0:
                raise ConfigError(f"--hold: must be >= 0 (m of return), got {self.hold}")
            if self.search not in (None, "sample"):
                raise ConfigError("--hold: only for rmpc with --search sample")
        if self.plan_solver is not None:
            from rmpc_jax.scene.compile import PlanSolver  # here only: --help stays light

            try:
                ps = PlanSolver.parse(self.plan_solver)
            except ValueError as e:
                raise ConfigError(f"--plan-solver: {e}") from None
            _fill(self, "plan_solver", None if ps.as_built else ps.label())
        if self.backend not in BACKENDS:
            raise ConfigError(f"--backend: unknown {self.backend!r}; known: {', '.join(BACKENDS)}")
        if self.backend == "warp":
            import importlib.util  # physics.warp.available() without importing JAX here

            if importlib.util.find_spec("warp") is None:
                raise ConfigError("--backend: 'warp' needs warp-lang (pip install 'rmpc_jax[warp]'); "
                                  "--backend auto picks the fastest installed")  # fmt: skip


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """How a study runs: its folder, processes, batches and cluster; never what an episode does.

    ``batch`` and ``devices`` change the compiled shapes, hence maybe the last bits
    (:mod:`rmpc_jax.study.evaluate`); the other fields only schedule the run.

    Attributes:
      batch: scenes per batched episode call (0: all scenes of a template at once).
      devices: shard each batch over this many local devices (None: 1; 0: all).
      workers: P, processes that share the units.
      part: ``(I, P)`` or ``(I, P, N)``: this process runs part I of P of the units,
        shared by what is left after the run file's first N episodes
        (:func:`rmpc_jax.study.runner.worker_command`; ``(I, P)``: by their sizes).
      cluster: who runs the episodes: ``"local"`` (this process, or ``workers`` local
        processes) or ``"ray"`` (Ray tasks, :mod:`rmpc_jax.study.cluster`).
      address: ``cluster="ray"``: the Ray cluster to join (``"auto"``, ``"host:port"`` or
        ``"ray://host:port"``; None: start a local Ray instance).
      gpus_per_task: ``cluster="ray"``: the GPU share each task asks Ray for, 0 or at least
        :data:`MIN_GPU_SHARE` (None: 1/4 of a GPU where the cluster has GPUs, else 0;
        settled by :func:`rmpc_jax.study.cluster.connect`).
      ship_code: ``cluster="ray"``: ship this checkout's ``rmpc_jax/`` and ``assets/`` to
        the workers (:func:`rmpc_jax.study.cluster.code_runtime_env`); else each machine
        needs the same code installed. Either way a task of other code fails its chunk.
      task_timeout: ``cluster="ray"``: seconds a chunk may go without a row before it is
        cancelled and listed as failed (:data:`TASK_TIMEOUT`, 4 h, unless given).
      fail_fast: ``cluster="ray"``: stop at the first chunk that fails for good, cancelling
        the others (else every chunk runs, and the failed ones are listed at the end).
      out: the run's folder (None: ``results/<timestamp>``).
      resume: continue the run in this folder.
      allow_code_change: resume even though the run's recorded code differs from this code
        (:mod:`rmpc_jax.study.provenance`; the change is recorded in ``code_history``).
    """

    batch: int = 1
    devices: int | None = None
    workers: int = 1
    part: tuple[int, ...] | None = None
    cluster: str = "local"
    address: str | None = None
    gpus_per_task: float | None = None
    ship_code: bool = False
    task_timeout: float = TASK_TIMEOUT
    fail_fast: bool = False
    out: pathlib.Path | None = None
    resume: pathlib.Path | None = None
    allow_code_change: bool = False

    def __post_init__(self):
        for name in ("out", "resume"):
            if getattr(self, name) is not None:
                _fill(self, name, pathlib.Path(getattr(self, name)))
        if self.part is not None:
            _fill(self, "part", tuple(self.part))
        _at_least_one(self, ("workers",))
        if self.batch < 0:
            raise ConfigError("--batch: must be >= 0")
        if self.devices is not None and self.devices < 0:
            raise ConfigError("--devices: must be >= 0")
        if self.part is not None and not (
            len(self.part) in (2, 3) and 0 <= self.part[0] < self.part[1] and min(self.part) >= 0
        ):
            raise ConfigError(f"--part: expected I/P or I/P/N with 0 <= I < P and N >= 0, "
                              f"got {self.part!r}")  # fmt: skip
        if self.cluster not in CLUSTERS:
            raise ConfigError(f"--cluster: unknown {self.cluster!r}; known: {', '.join(CLUSTERS)}")
        if self.cluster != "ray" and (self.address is not None or self.gpus_per_task is not None):
            raise ConfigError("--address/--gpus-per-task: only with --cluster ray")
        ray_only = (("--ship-code", self.ship_code), ("--fail-fast", self.fail_fast),
                    ("--task-timeout", self.task_timeout != TASK_TIMEOUT))  # fmt: skip
        given = [flag for flag, on in ray_only if on]
        if self.cluster != "ray" and given:
            raise ConfigError(f"{given[0]}: only with --cluster ray")
        if (isinstance(self.task_timeout, bool) or not isinstance(self.task_timeout, (int, float))
                or not 0 < self.task_timeout < float("inf")):  # fmt: skip
            raise ConfigError(f"--task-timeout: a finite number of seconds > 0, got {self.task_timeout!r}")
        if self.cluster == "ray" and self.workers > 1:
            raise ConfigError("--workers: local processes; with --cluster ray, Ray runs the "
                              "study's tasks on the cluster's CPUs and GPUs")  # fmt: skip
        if self.gpus_per_task is not None and not self.gpus_per_task >= 0:
            raise ConfigError(f"--gpus-per-task: must be >= 0, got {self.gpus_per_task}")
        if self.gpus_per_task and not MIN_GPU_SHARE <= self.gpus_per_task < float("inf"):
            raise ConfigError(f"--gpus-per-task: 0 (CPU tasks) or a share of at least "
                              f"{MIN_GPU_SHARE:g} of a GPU, got {self.gpus_per_task:g}")  # fmt: skip

    def folder(self) -> pathlib.Path:
        """The run's folder: ``resume``, else ``out``, else ``results/<timestamp>``."""
        stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
        return self.resume or self.out or pathlib.Path("results") / stamp


_GROUPS = {"world": WorldConfig, "planner": PlannerConfig, "run": RunConfig}
# Each flag's group (the derived "quick" is the world's).
_GROUP_OF = {f.name: g for g, cls in _GROUPS.items() for f in dataclasses.fields(cls)}


@dataclasses.dataclass(frozen=True)
class EvalConfig:
    """What a study runs: its episodes (``world``), planners (``planner``) and run (``run``).

    The planner's ``None`` settings are filled in here from the world's ``robot``
    (:func:`rmpc_jax.planners.defaults.planner_defaults`), and the settings that span two
    groups are checked here. ``config.json`` holds the flat form, :data:`FLAGS`:
    :meth:`to_flags` and :meth:`from_flags` (``EvalConfig.from_flags(samples=8)``, the
    ``sim_eval`` flags by their names) convert.
    """

    world: WorldConfig = dataclasses.field(default_factory=WorldConfig)
    planner: PlannerConfig = dataclasses.field(default_factory=PlannerConfig)
    run: RunConfig = dataclasses.field(default_factory=RunConfig)

    def __post_init__(self):
        world, planner = self.world, self.planner
        rmpc = ("samples", "horizon", "search", "iterations", "disturbance", "escape_after")
        given = {k: getattr(planner, k) for k in rmpc if getattr(planner, k) is not None}
        filled = planner_defaults(world.robot, "rmpc", given, planner.pose_approach is not False)
        if "escape_after" not in given and "escape_after" not in filled:
            filled["escape_after"] = 0
        if filled:  # replace checks the filled settings with the given ones
            planner = dataclasses.replace(planner, **filled)
            _fill(self, "planner", planner)
        car_only = world.scenes_file is None and world.robot != "rccar"
        if planner.escape_after and car_only:
            raise ConfigError("--escape-after: only for rmpc with --search sample and the car's "
                              "pose approach")  # fmt: skip
        if planner.pose_approach is True and car_only:
            raise ConfigError("--pose-approach: only for --robot rccar")
        if planner.backend == "warp" and (self.run.batch != 1 or self.run.devices not in (None, 1)):
            raise ConfigError("--backend: 'warp' steps one scene's model per call: use --batch 1 "
                              "(the default) and one device")  # fmt: skip

    @classmethod
    def from_flags(cls, **flags) -> EvalConfig:
        """The config of these ``sim_eval`` flags by name (:data:`FLAGS`; the rest default).

        Raises:
          TypeError: a name that is no flag (``quick`` is derived).
          ConfigError: a bad value, naming its flag.
        """
        parts = {g: {} for g in _GROUPS}
        for name, value in flags.items():
            if name not in _GROUP_OF or name == "quick":
                known = ", ".join(f for f in FLAGS if f != "quick")
                raise TypeError(f"EvalConfig.from_flags: unknown flag {name!r}; known: {known}")
            parts[_GROUP_OF[name]][name] = value
        return cls(**{g: cls_(**parts[g]) for g, cls_ in _GROUPS.items()})

    def to_flags(self) -> dict:
        """The flat form: every name of :data:`FLAGS` and its value, in that order."""
        return {k: getattr(getattr(self, _GROUP_OF[k]), k) for k in FLAGS}

    def replace(self, **flags) -> EvalConfig:
        """This config with the flags given changed, checked and filled as :meth:`from_flags`."""
        given = {k: v for k, v in self.to_flags().items() if k != "quick"}
        return EvalConfig.from_flags(**{**given, **flags})

    def to_json(self) -> dict:
        """The config as written to ``config.json``: :meth:`to_flags`, paths as strings, and extra keys.

        The extra keys are :data:`PLANNER_KEYS`, ``world_version``, the perturbed world's
        version (:data:`rmpc_jax.loop.host.WORLD_VERSION`), and with ``steps="auto"``
        ``budget_rule``, the per-scene budget's rule (:func:`rmpc_jax.study.budget.budget_rule`).
        """
        from rmpc_jax.loop.host import WORLD_VERSION
        from rmpc_jax.study.budget import budget_rule

        out = {k: (str(v) if isinstance(v, pathlib.Path) else v) for k, v in self.to_flags().items()}
        if self.world.scene_seeds is not None:
            out["scene_seeds"] = list(self.world.scene_seeds)  # as config.json holds it
        out = {**out, "planner_keys": PLANNER_KEYS, "world_version": WORLD_VERSION}
        if self.world.steps == "auto":
            out["budget_rule"] = budget_rule()
        return out


# ----------------------------------------------------------------------------- inputs


def check_scene_seeds(seeds) -> tuple[int, ...]:
    """``--scene-seeds`` as a tuple of distinct scene seeds in ``[0, SEED_LIMIT)``.

    Raises:
      ConfigError: not a non-empty sequence of such integers, or one seed twice.
    """
    if not isinstance(seeds, (list, tuple)) or not seeds:
        raise ConfigError(f"--scene-seeds: expected a non-empty list of scene seeds, got {seeds!r}")
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s < SEED_LIMIT:
            raise ConfigError(f"--scene-seeds: {s!r} is not a scene seed in [0, {SEED_LIMIT})")
    if len(set(seeds)) != len(seeds):
        twice = next(s for s in seeds if list(seeds).count(s) > 1)
        raise ConfigError(f"--scene-seeds: seed {twice} is given twice")
    return tuple(int(s) for s in seeds)


def parse_scene_seeds(spec: str) -> tuple[int, ...]:
    """``--scene-seeds`` from the command line: ``A:B`` (seeds A..B-1) or a JSON file of a list.

    Raises:
      ConfigError: neither form, or seeds :func:`check_scene_seeds` refuses.
    """
    if ":" in spec and not pathlib.Path(spec).exists():
        a, _, b = spec.partition(":")
        try:
            return check_scene_seeds(list(range(int(a), int(b))))
        except ValueError:
            raise ConfigError(f"--scene-seeds: expected A:B with A < B or a JSON file, got {spec!r}") from None
    try:
        raw = json.loads(pathlib.Path(spec).read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ConfigError(f"--scene-seeds: cannot read {spec}: {e}") from None
    return check_scene_seeds(raw)
