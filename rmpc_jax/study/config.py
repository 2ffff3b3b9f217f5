"""What a simulation study runs: :class:`EvalConfig`, its scenes and per-method settings.

The field names of :class:`EvalConfig` are the ``sim_eval`` flags, and every check raises a
:class:`ConfigError` that names the flag. :func:`load_scenes` gives the held-out scenes (or
those of a scenes file); :data:`PLANNER_KEYS` says how each episode's planner key is drawn.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import pathlib

from rmpc_jax.constants import CLUSTERS, DEFAULT_SCENES, MIN_GPU_SHARE, TASK_TIMEOUT
from rmpc_jax.constants import STUDY_BACKENDS as BACKENDS
from rmpc_jax.planners import METHODS
from rmpc_jax.planners.defaults import CEM_ITERATIONS, STUDY
from rmpc_jax.scene.mjcf import TABLE_FRICTIONS
from rmpc_jax.study.budget import CONTROL_DT, MAX_STEPS, capped_auto_steps
from rmpc_jax.variants import DEFAULT_VARIATION

SAMPLED = ("rmpc", "mpc", "open_loop")  # methods that roll out K samples per scene
# How the planner key of an episode is drawn, recorded in config.json. Runs written before
# this entry existed drew with the method's index in their own --methods list instead.
PLANNER_KEYS = "fold_in(PRNGKey(seed), 1000 * scene + METHODS.index(method))"
# --seed lies in [0, SEED_LIMIT): the perturbed world's default_rng([seed, scene]) takes no
# negative seed, and PRNGKey keeps a seed's low 32 bits (JAX without x64), so that seed
# 2**32 would draw the planner keys of seed 0 and -1 those of 2**32 - 1.
SEED_LIMIT = 2**32


class ConfigError(ValueError):
    """A study's flags or input files are wrong; the message names the flag."""


@dataclasses.dataclass(frozen=True)
class EvalConfig:
    """What a study runs. Field names are the ``sim_eval`` flags (``--num-objects``: ``num_objects``).

    ``None`` fields take the defaults of the run's kind: a quick run (neither ``scenes`` nor
    ``scenes_file`` given) uses one template, a full run every template; ``samples``,
    ``horizon``, ``search``, ``iterations`` and ``disturbance`` are the robot kind's study
    settings (:data:`rmpc_jax.planners.defaults.STUDY`, by ``robot``, also for a
    ``scenes_file``); ``perception`` defaults to on in the perturbed world.

    Attributes:
      scenes: number of held-out scenes (or of the first scenes of ``scenes_file``).
      scenes_file: a JSON list of version-1 scenes instead of random held-out scenes.
      scene_seeds: the seeds of the random scenes instead of the held-out seeds, in their
        order (development studies draw these from :data:`rmpc_jax.scene.DEV_SEEDS`, e.g.
        by stratum with ``experiments.strata``); ``scenes`` takes the first of them.
      methods: the methods to run, a subset of :data:`rmpc_jax.planners.METHODS`.
      seed: the planner PRNG seed (and the perturbed worlds'), in ``[0, SEED_LIMIT)``.
      num_objects: objects per random scene, target included.
      robot: robot kind of random scenes.
      pose_approach: RC car: approach along Reeds-Shepp paths (rmp, rmpc); None: the robot's
        default (on for the car).
      shaping: rmpc: scale of the potential-based reward shaping.
      search: rmpc's search over the weights, ``"cem"`` (warm-started cross-entropy
        refinement) or ``"sample"`` (the paper's K independent draws); None: the robot's.
      iterations: rmpc ``search="cem"``: look-aheads of K per step (None: the robot's for
        its search, else :data:`~rmpc_jax.planners.defaults.CEM_ITERATIONS`; 1 for
        ``"sample"``).
      elites: rmpc ``search="cem"``: the best samples that refit the distribution (None:
        the planner's default, ``max(2, K // 8)``).
      variants: rmpc: G, model variants each sample is imagined in (1: plain; > 1: robust
        RMPC, :mod:`rmpc_jax.variants`).
      variation: robust rmpc: the variants' objects' friction and mass within ``1 +- this``.
      quantile: robust rmpc: score a sample by this quantile of its G returns (None: mean).
      disturbance: rmpc: the look-ahead reward's weight of the obstacles' motion
        (:func:`rmpc_jax.physics.rollout.reward`).
      escape_after: rmpc with ``search="sample"`` and the pose approach: the escape from a
        stall at the hand-over after this many control steps (:mod:`rmpc_jax.planners.sample`;
        0: off; None: the robot's study setting for the ``"sample"`` search, else 0).
      push_plan: rmpc, rmp and mpc push toward the sub-goals of a plan of push legs round
        the obstacles (:mod:`rmpc_jax.planners.push_plan`).
      tie_break: rmpc with ``search="sample"``: rank samples whose returns tie by how near
        their last look-ahead state is to the pre-push pose (``make(tie_break=True)``; with
        ``push_plan``, the pose of the plan's next push).
      samples: K, samples per planning step (rmpc, mpc, open_loop).
      horizon: H, look-ahead control steps (rmpc, mpc).
      lookahead_substeps: S_L, the look-ahead's physics steps per 0.1 s control step, each
        of ``0.1 s / S_L`` (rmpc, mpc, open_loop; :class:`rmpc_jax.planners.base.Spec`);
        None: the world's 5 of 0.02 s. The worlds keep their own timestep.
      steps: T, control steps per episode, or ``"auto"`` (the default): each scene's own
        budget (:func:`rmpc_jax.study.budget.auto_steps`, from its path length and the
        robot kind's floor); at most :data:`~rmpc_jax.study.budget.MAX_STEPS` either way.
      world: ``"ideal"`` (MJX, the planning model) or ``"perturbed"`` (C MuJoCo).
      perception: perturbed world: observe through rendered, recomposed point clouds.
      true_yaw: perturbed world with perception: the objects' positions from perception,
        their yaw from the world (the perception ablation).
      pose_noise: perturbed world without perception: true poses with 5 mm / 2 deg noise
        (True) or exact (False).
      batch: scenes per batched episode call (0: all scenes of a template at once).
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
      devices: shard each batch over this many local devices (None: 1; 0: all).
      single_template: keep only held-out scenes of the first scene's template.
      prune_pairs: plan without obstacle-obstacle contact pairs.
      plan_solver: the planning model's solver settings, ``"I,LS,TOL[,norefsafe]"``
        (:meth:`rmpc_jax.scene.compile.PlanSolver.parse`, kept in its canonical form); None
        (and the as-built ``"6,10,1e-8"``, which becomes None): as built. The worlds keep theirs.
      table_friction: the planar model's table friction, ``"axes"`` or ``"isotropic"``
        (:func:`rmpc_jax.scene.compile_scene`); in the ideal world it is the world's too.
      backend: the look-ahead's physics of the sampling planners, ``"mjx"``, ``"c"`` (C
        MuJoCo on a thread pool, :mod:`rmpc_jax.physics.c`), ``"warp"`` (MuJoCo Warp with
        resident data, :mod:`rmpc_jax.physics.warp`: warp-lang, a GPU, ``batch`` 1) or
        ``"auto"`` (the fastest installed: :func:`resolve_backend`, applied and said by
        :func:`rmpc_jax.study.evaluate.run_study` before the config is saved).
      out: the run's folder (None: ``results/<timestamp>``).
      resume: continue the run in this folder.
      allow_code_change: resume even though the run's recorded code differs from this code
        (:mod:`rmpc_jax.study.provenance`; the change is recorded in ``code_history``).
      quick: whether this is the quick run (derived; kept in ``config.json``).
    """

    scenes: int | None = None
    scenes_file: pathlib.Path | None = None
    scene_seeds: tuple[int, ...] | None = None
    methods: tuple[str, ...] = METHODS
    seed: int = 0
    num_objects: int = 3
    robot: str = "pusher"
    pose_approach: bool | None = None
    shaping: float = 0.0
    search: str | None = None
    iterations: int | None = None
    elites: int | None = None
    variants: int = 1
    variation: float = DEFAULT_VARIATION
    quantile: float | None = None
    disturbance: float | None = None
    escape_after: int | None = None
    push_plan: bool = False
    tie_break: bool = False
    samples: int | None = None
    horizon: int | None = None
    lookahead_substeps: int | None = None
    steps: int | str = "auto"
    world: str = "ideal"
    perception: bool | None = None
    true_yaw: bool = False
    pose_noise: bool = True
    batch: int = 1
    workers: int = 1
    part: tuple[int, ...] | None = None
    cluster: str = "local"
    address: str | None = None
    gpus_per_task: float | None = None
    ship_code: bool = False
    task_timeout: float = TASK_TIMEOUT
    fail_fast: bool = False
    devices: int | None = None
    single_template: bool | None = None
    prune_pairs: bool = False
    plan_solver: str | None = None
    table_friction: str = "axes"
    backend: str = "auto"
    out: pathlib.Path | None = None
    resume: pathlib.Path | None = None
    allow_code_change: bool = False
    quick: bool | None = None

    def __post_init__(self):
        from rmpc_jax.robots import ROBOTS

        fill = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731
        quick = self.scenes is None and self.scenes_file is None and self.scene_seeds is None
        fill("quick", quick)
        fill("methods", tuple(self.methods))
        for name, path in (("scenes_file", self.scenes_file), ("out", self.out), ("resume", self.resume)):
            if path is not None:
                fill(name, pathlib.Path(path))
        if self.scene_seeds is not None:
            fill("scene_seeds", check_scene_seeds(self.scene_seeds))
            if self.scenes_file is not None:
                raise ConfigError("--scene-seeds: give either it or --scenes-file, not both")
            if isinstance(self.scenes, int) and self.scenes > len(self.scene_seeds):
                raise ConfigError(f"--scenes: {self.scenes} asked for, --scene-seeds gives "
                                  f"{len(self.scene_seeds)}")  # fmt: skip
        if self.robot not in ROBOTS:
            raise ConfigError(f"--robot: unknown {self.robot!r}; known: {', '.join(ROBOTS)}")
        if self.robot not in STUDY:
            raise ConfigError(f"--robot: {self.robot!r} has no study settings "
                              "(rmpc_jax.planners.defaults.STUDY)")  # fmt: skip
        study = STUDY[self.robot]
        for name in ("samples", "horizon", "search", "disturbance"):
            if getattr(self, name) is None:
                fill(name, getattr(study, name))
        if self.iterations is None:
            own = study.iterations if self.search == study.search else CEM_ITERATIONS
            fill("iterations", own if self.search == "cem" else 1)
        if self.escape_after is None:
            own = study.escape_after if self.search == "sample" and self.pose_approach is not False else 0
            fill("escape_after", own)
        if self.perception is None:
            fill("perception", self.world == "perturbed")
        if self.single_template is None:
            fill("single_template", quick)
        if self.part is not None:
            fill("part", tuple(self.part))
        bad = [m for m in self.methods if m not in METHODS]
        if bad:
            raise ConfigError(f"--methods: unknown {bad[0]!r}; known: {', '.join(METHODS)}")
        if not self.methods:
            raise ConfigError(f"--methods: none given; known: {', '.join(METHODS)}")
        if isinstance(self.steps, str) and self.steps != "auto":
            raise ConfigError(f"--steps: a number of control steps or 'auto', got {self.steps!r}")
        for name in ("samples", "horizon", "steps", "workers", "num_objects"):
            if name == "steps" and self.steps == "auto":
                continue
            if getattr(self, name) < 1:
                raise ConfigError(f"--{name.replace('_', '-')}: must be >= 1")
        if self.lookahead_substeps is not None and self.lookahead_substeps < 1:
            raise ConfigError("--lookahead-substeps: must be >= 1")
        if self.plan_solver is not None:
            from rmpc_jax.scene.compile import PlanSolver  # here only: --help stays light

            try:
                ps = PlanSolver.parse(self.plan_solver)
            except ValueError as e:
                raise ConfigError(f"--plan-solver: {e}") from None
            fill("plan_solver", None if ps.as_built else ps.label())
        if self.backend not in BACKENDS:
            raise ConfigError(f"--backend: unknown {self.backend!r}; known: {', '.join(BACKENDS)}")
        if self.backend == "warp":
            import importlib.util  # physics.warp.available() without importing JAX here

            if importlib.util.find_spec("warp") is None:
                raise ConfigError("--backend: 'warp' needs warp-lang (pip install 'rmpc_jax[warp]'); "
                                  "--backend auto picks the fastest installed")  # fmt: skip
            if self.batch != 1 or self.devices not in (None, 1):
                raise ConfigError("--backend: 'warp' steps one scene's model per call: use --batch 1 "
                                  "(the default) and one device")  # fmt: skip
        if self.search not in ("sample", "cem"):
            raise ConfigError(f"--search: unknown {self.search!r}; known: sample, cem")
        if self.iterations < 1:
            raise ConfigError("--iterations: must be >= 1")
        if self.search == "sample" and (self.iterations != 1 or self.elites is not None):
            raise ConfigError("--iterations/--elites: only for --search cem (--search sample "
                              "draws K samples once per step)")  # fmt: skip
        if self.elites is not None and not 1 <= self.elites <= self.samples:
            raise ConfigError(f"--elites: must be in [1, K = {self.samples}], got {self.elites}")
        if self.table_friction not in TABLE_FRICTIONS:
            raise ConfigError(f"--table-friction: unknown {self.table_friction!r}; "
                              f"known: {', '.join(TABLE_FRICTIONS)}")  # fmt: skip
        if self.variants < 1:
            raise ConfigError("--variants: must be >= 1")
        if not 0.0 <= self.variation < 1.0:
            raise ConfigError(f"--variation: must be in [0, 1), got {self.variation}")
        if self.quantile is not None and not (0.0 < self.quantile < 1.0 and self.variants > 1):
            raise ConfigError(f"--quantile: must be in (0, 1), with --variants > 1, got {self.quantile}")
        if self.batch < 0:
            raise ConfigError("--batch: must be >= 0")
        if not self.shaping >= 0.0:
            raise ConfigError("--shaping: must be >= 0")
        if not self.disturbance >= 0.0:
            raise ConfigError("--disturbance: must be >= 0")
        if self.escape_after < 0:
            raise ConfigError("--escape-after: must be >= 0 (0: off)")
        if self.escape_after and (self.search != "sample" or self.pose_approach is False
                                  or (self.scenes_file is None and self.robot != "rccar")):
            raise ConfigError("--escape-after: only for rmpc with --search sample and the car's "
                              "pose approach")  # fmt: skip
        if not isinstance(self.push_plan, bool):
            raise ConfigError(f"--push-plan: must be True or False, got {self.push_plan!r}")
        if not isinstance(self.tie_break, bool):
            raise ConfigError(f"--tie-break: must be True or False, got {self.tie_break!r}")
        if self.tie_break and self.search != "sample":
            raise ConfigError("--tie-break: only for rmpc with --search sample")
        if self.pose_approach is True and self.scenes_file is None and self.robot != "rccar":
            raise ConfigError("--pose-approach: only for --robot rccar")
        if self.part is not None and not (
            len(self.part) in (2, 3) and 0 <= self.part[0] < self.part[1] and min(self.part) >= 0
        ):
            raise ConfigError(f"--part: expected I/P or I/P/N with 0 <= I < P and N >= 0, "
                              f"got {self.part!r}")  # fmt: skip
        if self.scenes is not None and self.scenes < 1:
            raise ConfigError("--scenes: must be >= 1")
        if self.perception and self.world != "perturbed":
            raise ConfigError("--perception needs --world perturbed")
        if self.true_yaw and not self.perception:
            raise ConfigError("--true-yaw needs --world perturbed with perception")
        if not self.pose_noise and (self.world != "perturbed" or self.perception):
            raise ConfigError("--no-pose-noise needs --world perturbed --no-perception")
        if self.world not in ("ideal", "perturbed"):
            raise ConfigError(f"--world: unknown {self.world!r}; known: ideal, perturbed")
        if self.devices is not None and self.devices < 0:
            raise ConfigError("--devices: must be >= 0")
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
        if (isinstance(self.seed, bool) or not isinstance(self.seed, int)
                or not 0 <= self.seed < SEED_LIMIT):  # fmt: skip
            raise ConfigError(f"--seed: an integer in [0, 2**32), got {self.seed!r} (the perturbed "
                              "world's default_rng takes no negative seed, PRNGKey 32 bits)")  # fmt: skip
        if self.steps != "auto" and self.steps > MAX_STEPS:
            raise ConfigError(f"--steps: at most MAX_STEPS = {MAX_STEPS} control steps "
                              f"({MAX_STEPS * CONTROL_DT:g} s, rmpc_jax.study.budget), got {self.steps}")  # fmt: skip

    def to_json(self) -> dict:
        """The config as written to ``config.json``: paths as strings, and extra keys.

        The extra keys are :data:`PLANNER_KEYS`, ``world_version``, the perturbed world's
        version (:data:`rmpc_jax.loop.host.WORLD_VERSION`), and with ``steps="auto"``
        ``budget_rule``, the per-scene budget's rule (:func:`rmpc_jax.study.budget.budget_rule`).
        """
        from rmpc_jax.loop.host import WORLD_VERSION
        from rmpc_jax.study.budget import budget_rule

        out = {k: (str(v) if isinstance(v, pathlib.Path) else v)
               for k, v in dataclasses.asdict(self).items()}  # fmt: skip
        if self.scene_seeds is not None:
            out["scene_seeds"] = list(self.scene_seeds)  # as config.json holds it
        out = {**out, "planner_keys": PLANNER_KEYS, "world_version": WORLD_VERSION}
        if self.steps == "auto":
            out["budget_rule"] = budget_rule()
        return out

    def folder(self) -> pathlib.Path:
        """The run's folder: ``resume``, else ``out``, else ``results/<timestamp>``."""
        stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
        return self.resume or self.out or pathlib.Path("results") / stamp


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


def load_scenes(cfg: EvalConfig) -> list[dict]:
    """The evaluation scenes as ``{"scene": i, "seed": s or None, "obj": Scene}``.

    Raises:
      ConfigError: an unreadable or invalid ``scenes_file``, too few held-out scenes, or a
        scene whose budget would pass the cap (:func:`check_budgets`).
    """
    items = _scenes(cfg)
    check_budgets(cfg, items)
    return items


def check_budgets(cfg: EvalConfig, items: list[dict]) -> None:
    """Refuse a scene whose ``--steps auto`` budget would pass :data:`~rmpc_jax.study.budget.MAX_STEPS`.

    Raises:
      ConfigError: naming the scene (its place in ``scenes_file``, or its held-out seed).
    """
    if cfg.steps != "auto":
        return  # a fixed --steps is checked by EvalConfig
    for it in items:
        try:
            capped_auto_steps(it["obj"])
        except ValueError as e:
            where = (f"--scenes-file: scenes[{it['scene']}]" if it["seed"] is None
                     else f"--scenes: scene {it['scene']} (seed {it['seed']})")  # fmt: skip
            raise ConfigError(f"{where}: {e}") from None


def _scenes(cfg: EvalConfig) -> list[dict]:
    """The scenes of :func:`load_scenes`, their budgets unchecked."""
    from rmpc_jax.scene import HELDOUT_SEED_START, HELDOUT_SEEDS, Scene, random_scene

    if cfg.scenes_file is not None:
        try:
            raw = json.loads(cfg.scenes_file.read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise ConfigError(f"--scenes-file: cannot read {cfg.scenes_file}: {e}") from None
        if not isinstance(raw, list):
            raise ConfigError("--scenes-file: expected a JSON list of scenes")
        items = []
        for i, r in enumerate(raw):
            try:
                items.append({"scene": i, "seed": None, "obj": Scene.from_dict(r)})
            except ValueError as e:
                raise ConfigError(f"--scenes-file: scenes[{i}]: {e}") from None
        return items[: cfg.scenes] if cfg.scenes else items
    if cfg.scene_seeds is not None:
        seeds = cfg.scene_seeds[: cfg.scenes] if cfg.scenes else cfg.scene_seeds
        return [{"scene": i, "seed": s, "obj": random_scene(s, num_objects=cfg.num_objects, robot=cfg.robot)}
                for i, s in enumerate(seeds)]  # fmt: skip
    n = cfg.scenes or DEFAULT_SCENES
    items, seed = [], HELDOUT_SEED_START
    first_template = None
    while len(items) < n:
        if seed >= HELDOUT_SEEDS.stop:
            raise ConfigError(f"--scenes: only {len(items)} held-out scenes (of {len(HELDOUT_SEEDS)})"
                              + (" match the first template" if cfg.single_template else ""))  # fmt: skip
        s = random_scene(seed, num_objects=cfg.num_objects, robot=cfg.robot)
        key = s.template_key()
        first_template = first_template or key
        if not cfg.single_template or key == first_template:
            items.append({"scene": len(items), "seed": seed, "obj": s})
        seed += 1
    return items


def resolve_backend(backend: str, batch: int = 1, devices: int | None = None, say=None) -> str:
    """``"auto"`` to the fastest installed back end that runs this study; others as given.

    :func:`rmpc_jax.physics.backend.fastest_backend`: ``"warp"`` where JAX and Warp see an
    NVIDIA GPU and warp-lang is installed (and the study steps one scene per call on one
    device, ``batch`` 1: else ``"mjx"``), else ``"c"`` where JAX's default device is a CPU,
    else ``"mjx"``. ``say(text)``, if given, is told which and why. Starts JAX's backend:
    call it after ``XLA_FLAGS`` are set.
    """
    if backend != "auto":
        return backend
    from rmpc_jax.physics.backend import fastest_backend

    picked, why = fastest_backend()
    if picked == "warp" and (batch != 1 or devices not in (None, 1)):
        picked, why = "mjx", f"{why}, but Warp steps one scene per call and this run batches more"
    if say is not None:
        say(f"--backend auto: {picked} ({why})")
    return picked


def search_config(search: str, iterations: int | None = None, elites: int | None = None) -> dict:
    """Rmpc's :func:`rmpc_jax.planners.make_planner` search settings of these flags.

    ``iterations`` None: :data:`CEM_ITERATIONS` for ``"cem"``; ``elites`` None: the planner's.
    """
    if search != "cem":
        return {"search": search}
    out = {"search": search, "iterations": iterations or CEM_ITERATIONS}
    return out if elites is None else {**out, "elites": elites}


def planner_config(method: str, cfg: EvalConfig, steps: int | None = None) -> dict:
    """The :func:`rmpc_jax.planners.make_planner` settings of ``method``.

    ``steps``: the episode budget of the scenes it plans for (default ``cfg.steps``).
    """
    backend = resolve_backend(cfg.backend, cfg.batch, cfg.devices)
    look = {} if backend == "mjx" else {"backend": backend}
    if cfg.lookahead_substeps is not None:
        look["lookahead_substeps"] = cfg.lookahead_substeps
    if method == "rmpc":
        robust = ({"variants": cfg.variants, "variation": cfg.variation, "quantile": cfg.quantile}
                  if cfg.variants > 1 else {})  # fmt: skip
        return {"samples": cfg.samples, "horizon": cfg.horizon, "shaping": cfg.shaping,
                "disturbance": cfg.disturbance,
                "escape_after": cfg.escape_after,
                **({"tie_break": True} if cfg.tie_break else {}),
                **search_config(cfg.search, cfg.iterations, cfg.elites), **robust, **look}  # fmt: skip
    if method == "mpc":
        return {"samples": cfg.samples, "horizon": cfg.horizon, **look}
    if method == "open_loop":
        return {"samples": cfg.samples, "steps": cfg.steps if steps is None else steps, **look}
    return {}


def method_index(method: str) -> int:
    """The index of ``method`` in :data:`rmpc_jax.planners.METHODS` (its planner-key stream)."""
    return METHODS.index(method)


def check_planner_keys(saved: dict, folder: pathlib.Path) -> None:
    """Refuse to resume a run whose planner keys were drawn otherwise than :data:`PLANNER_KEYS`.

    A run written before ``config.json`` recorded ``planner_keys`` drew each method's keys
    with its index in that run's ``--methods``; resuming it is safe only where every method
    has the same index in :data:`rmpc_jax.planners.METHODS` (e.g. all methods, in order).

    Raises:
      ConfigError: the resumed episodes would be drawn with other keys than the saved ones.
    """
    if saved.get("planner_keys") == PLANNER_KEYS:
        return
    listed = list(saved.get("methods") or [])
    moved = [m for i, m in enumerate(listed) if m in METHODS and METHODS.index(m) != i]
    if "planner_keys" in saved or moved:
        how = (f"as {saved['planner_keys']}" if "planner_keys" in saved
               else f"by each method's place in --methods {','.join(listed)}")  # fmt: skip
        raise ConfigError(f"--resume: {folder} drew its planner keys {how}, this version as "
                          f"{PLANNER_KEYS}; resuming would mix the two in one run: write to a "
                          "new --out")  # fmt: skip
