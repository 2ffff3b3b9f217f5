"""A study on a Ray cluster: chunks of its units as Ray tasks, their rows streamed to the driver.

``sim_eval --cluster ray`` hands the episodes to Ray (https://docs.ray.io), which schedules
the tasks over the cluster's machines and hands each one its share of a GPU. The driver
submits the chunks, appends their rows and runs a chunk again where its worker died.

* :func:`connect` joins the cluster at ``--address`` (or starts a local Ray instance),
  optionally shipping this checkout's code to the workers, and settles each task's GPU
  share and ``--backend auto`` for the machines the tasks run on.
* :func:`make_chunks` splits the units (one per (method, template)) into chunks of scenes
  of one unit when the cluster has more task slots than there are units; a chunk is whole
  batches of its unit, so that it batches as the unit does in one process.
* :func:`chunk_rows` is a task: a Ray generator that runs one chunk in a worker process and
  yields each episode's row as its batch ends. A worker process keeps the planners it
  compiled (:data:`_WORKER`), so that several chunks of one unit compile it once.
* :func:`run_chunks` is the driver: it appends each row to the run's
  :class:`~rmpc_jax.study.store.EpisodeStore` as it arrives, so the workers need no shared
  filesystem, and the store keeps every (scene, method) pair once.

The code. Every task runs the driver's code or none: the driver passes its fingerprint
(:func:`rmpc_jax.study.provenance.fingerprint`) to every task, and a task whose own differs
fails its chunk with both (:class:`CodeMismatch`) before it yields a row. A worker finds the
code on its machine (the same checkout or install), unless the driver ships it
(``--ship-code``): a job-level ``runtime_env`` whose ``working_dir`` holds
this checkout's ``rmpc_jax/`` and ``assets/`` (:func:`code_runtime_env`; the package finds
its assets beside itself, :data:`rmpc_jax.library.ASSETS_DIR`). Ray uploads a local folder
only for a whole job (``ray.init``), not for one task, so the code travels only where this
module starts the driver's Ray connection; Python packages are not shipped.

Failures. A chunk whose worker process or machine died (:func:`system_failures`) is run
again by the driver, for its scenes whose rows have not arrived, ``retries`` times. An
exception in the study's code is not retried (it would fail again), nor a chunk that ran
out of time: a chunk fails when ``--task-timeout`` seconds pass with no row from it (its
first batch, compile included; with Ray Client, its whole run, see :func:`run_chunks`),
and is cancelled. The driver lists every failed chunk when the run ends (or stops at the
first, ``--fail-fast``); their episodes are left for ``--resume``.

Ray is an optional dependency (``pip install -e ".[cluster]"``): it is imported inside the
functions that use it, never when this module is imported.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
import pathlib
import socket
import sys
import time
from collections.abc import Iterator, Mapping, Sequence
from collections.abc import Set as AbstractSet
from typing import NamedTuple

from rmpc_jax.study import batching, provenance, store
from rmpc_jax.study.config import ConfigError, EvalConfig
from rmpc_jax.study.units import unit_episodes

EXTRA = 'pip install -e ".[cluster]"'
MAX_RETRIES = 3  # the driver runs a chunk again this often when its worker process or machine dies
TASK_CPUS = 1  # CPUs a task asks for; its threads (OMP_NUM_THREADS) follow
DEFAULT_GPU_SHARE = 0.25  # four chunks share a GPU unless --gpus-per-task says otherwise
GPU_MEMORY = 0.9  # of a GPU, split among the tasks that share it (XLA_PYTHON_CLIENT_MEM_FRACTION)
POLL_S = 1.0  # s between the driver's checks of its chunks' clocks
# Sessions a Ray Client driver (ray://) tries: the session process that the client server
# forks for it dies at start now and then (a gRPC fork race, ray-project/ray#63202, ~7 % of
# sessions), which the client sees as an "Initialization failure from server".
CLIENT_TRIES = 3
# The driver's environment variables that travel to the tasks (they run on other machines).
FORWARDED_ENV = ("XLA_FLAGS", "XLA_PYTHON_CLIENT_MEM_FRACTION", "JAX_COMPILATION_CACHE_DIR")
# Fault injection for tests, read by each task from its own environment; nothing forwards it
# from the driver's: a test passes it in run_chunks(runtime_env=...). JSON with any of
#   "raise_on": [[method, scene], ...]  a task whose chunk runs one of them raises before
#                                       its rows;
#   "exit_on": [[method, scene], ...]   ... ends its worker process before its rows (every
#                                       attempt);
#   "kill_after": [N, PATH]   the first task to yield N rows (it creates PATH) ends its process;
#   "wait_after": [N, DIR, [method, scene] or null]  a task (whose chunk runs that) that
#                             yielded N rows writes DIR/<pid>, {"node": its Ray node id,
#                             "method", "scenes", "sent"}, and waits until DIR/go exists.
FAULTS_ENV = "RMPC_JAX_CLUSTER_FAULTS"
# EvalConfig fields that only schedule a run; the rest (and the scenes) key a worker's cache.
SCHEDULING = ("out", "resume", "workers", "part", "cluster", "address", "gpus_per_task", "quick",
              "allow_code_change", "ship_code", "task_timeout", "fail_fast")  # fmt: skip
# What a shipped working_dir holds: the package and its assets, nothing else of the checkout
# (gitignore patterns; the root itself is ".", which "/*" matches too).
SHIPPED = ["/*", "!.", "!/rmpc_jax", "!/assets", "__pycache__"]

# In a Ray worker process: the study it serves ("key", see study_key) and what it compiled
# for it ("compiled": {scene: CompiledScene}, "planners": {(method, template): (planner, fn)}).
_WORKER: dict = {}


class Chunk(NamedTuple):
    """Scenes of one unit that one Ray task runs.

    Attributes:
      method: the unit's method.
      template: the unit's template key.
      scenes: scene indices, in the unit's order.
    """

    method: str
    template: tuple
    scenes: tuple[int, ...]

    def name(self) -> str:
        """``method / robot/kind/kind, scenes [...]``, for messages."""
        return f"{self.method} / {'/'.join([self.template[0], *self.template[1]])}, scenes {list(self.scenes)}"


def import_ray():
    """The ``ray`` module.

    Raises:
      ConfigError: Ray is not installed; the message names the extra that installs it.
    """
    try:
        import ray
    except ImportError:
        raise ConfigError(f"--cluster ray: Ray is not installed; install the cluster extra: {EXTRA}") from None
    return ray


# ----------------------------------------------------------------------------- the plan


def gpu_share(asked: float | None, node_gpus: float) -> float:
    """The GPU share each task asks for: ``asked`` (``--gpus-per-task``), else the default.

    Args:
      asked: ``--gpus-per-task`` (None: :data:`DEFAULT_GPU_SHARE` where the cluster has GPUs).
      node_gpus: the most GPUs any one machine of the cluster has.

    Raises:
      ConfigError: a share that no machine can give (Ray would wait for it forever).
    """
    if asked is None:
        return DEFAULT_GPU_SHARE if node_gpus > 0 else 0.0
    if asked > node_gpus:
        raise ConfigError(f"--gpus-per-task: {asked:g} asked; the cluster's machines have at "
                          f"most {node_gpus:g} GPUs each")  # fmt: skip
    return float(asked)


def task_slots(resources: Mapping[str, float], gpus_per_task: float) -> int:
    """How many tasks the cluster runs at once: :data:`TASK_CPUS` CPUs each, and ``gpus_per_task``."""
    slots = int(resources.get("CPU", 0) // TASK_CPUS)
    if gpus_per_task > 0:
        slots = min(slots, int(resources.get("GPU", 0) / gpus_per_task + 1e-9))
    return max(1, slots)


def task_options(gpus_per_task: float, env: Mapping[str, str] | None = None) -> dict:
    """``ray.remote`` options of a chunk task.

    :data:`TASK_CPUS` CPUs and ``gpus_per_task`` of a GPU. Ray retries nothing: the driver
    runs a chunk again where its worker died (:func:`run_chunks`). CPU tasks reuse their
    worker process, and with it its compiled planners; a GPU task's process ends with the
    task (Ray's default for GPU tasks: its JAX stays on the GPU it started on, which a later
    task may not be given). Tasks sharing a GPU split :data:`GPU_MEMORY` of it instead of
    each preallocating most of it, whatever ``XLA_PYTHON_CLIENT_MEM_FRACTION`` the driver
    has; a CPU task's JAX runs on the CPU (``JAX_PLATFORMS=cpu``), so that on a GPU host it
    takes no GPU memory. ``OMP_NUM_THREADS`` is the task's CPUs, for the libraries that
    size their thread pools by it.

    Args:
      gpus_per_task: the GPU share (0: CPU tasks).
      env: the driver's environment (default ``os.environ``); :data:`FORWARDED_ENV` travel.
    """
    env = os.environ if env is None else env
    env_vars = {k: env[k] for k in FORWARDED_ENV if k in env}
    env_vars["OMP_NUM_THREADS"] = str(TASK_CPUS)
    if 0 < gpus_per_task < 1:
        env_vars["XLA_PYTHON_CLIENT_MEM_FRACTION"] = f"{GPU_MEMORY * gpus_per_task:.3f}"
    if gpus_per_task == 0:
        env_vars["JAX_PLATFORMS"] = "cpu"
    return {"num_cpus": TASK_CPUS, "num_gpus": gpus_per_task, "max_retries": 0,
            "retry_exceptions": False, "max_calls": 1 if gpus_per_task > 0 else 0,
            "runtime_env": {"env_vars": env_vars}}  # fmt: skip


def code_runtime_env() -> dict:
    """The job-level ``runtime_env`` that ships this checkout's ``rmpc_jax/`` and ``assets/``.

    Raises:
      ConfigError: the imported package has no ``assets/`` beside it (an installed one,
        not a checkout): there is nothing to ship its assets from.
    """
    import rmpc_jax
    from rmpc_jax.library import ASSETS_DIR

    package = pathlib.Path(rmpc_jax.__file__).resolve().parent
    if not ASSETS_DIR.is_dir() or ASSETS_DIR.parent != package.parent:
        raise ConfigError(f"--ship-code: the rmpc_jax package at {package} has no assets/ "
                          "beside it (not a checkout?): install the code on every machine "
                          "instead")  # fmt: skip
    return {"working_dir": str(package.parent), "excludes": list(SHIPPED)}


def chunk_batch_size(cfg: EvalConfig, method: str, group: list[dict]) -> int:
    """The batch size a task will run ``method`` on ``group`` at, as the driver can tell.

    :func:`rmpc_jax.study.units.unit_episodes` decides on the worker by
    :func:`rmpc_jax.study.batching.batch_size`; this applies it for CPU tasks
    (``gpus_per_task`` 0) and ``--devices`` N (0, all devices, counts as one), so that
    chunks are whole batches of the unit. Builds only the first scene's
    ``MjModel``: the driver starts no JAX device.
    """
    import mujoco

    from rmpc_jax.scene import scene_mjcf

    nd = cfg.run.devices or 1
    nv = 0
    if not cfg.run.gpus_per_task:
        xml = scene_mjcf(group[0]["obj"], "planar", posed=False, keyframe=False,
                         table_friction=cfg.world.table_friction)  # fmt: skip
        nv = mujoco.MjModel.from_xml_string(xml).nv
    return batching.batch_size(cfg, method, len(group), nv, nd, cpu=not cfg.run.gpus_per_task)


def make_chunks(units: Sequence[tuple[str, tuple, Sequence[int], int]], slots: int) -> list[Chunk]:
    """Split units into chunks, finer than one per unit when ``slots`` outnumber the units.

    Each unit gets a number of chunks in proportion to its scenes (at least one, at most one
    per batch), so that about ``slots`` chunks run at once; a chunk is whole batches of its
    unit, taken in the unit's order. A unit compiles once per worker process that runs
    one of its chunks.

    Args:
      units: ``(method, template key, scene indices left, batch size)``.
      slots: tasks the cluster runs at once (:func:`task_slots`).

    Returns:
      The chunks, unit by unit, each unit's in its order.
    """
    total = sum(len(u[2]) for u in units)
    chunks = []
    for method, template, scenes, size in units:
        batches = -(-len(scenes) // size)
        pieces = 1 if slots <= len(units) else min(batches, max(1, round(slots * len(scenes) / total)))
        per = -(-batches // pieces) * size  # scenes per chunk: whole batches
        chunks += [Chunk(method, template, tuple(scenes[i : i + per]))
                   for i in range(0, len(scenes), per)]  # fmt: skip
    return chunks


def study_key(cfg: EvalConfig, groups: Mapping[tuple, list[dict]]) -> str:
    """A digest of what a worker's compiled scenes and planners depend on: flags and scenes."""
    flags = {k: v for k, v in cfg.to_json().items() if k not in SCHEDULING}
    scenes = [[it["scene"], it["obj"].to_dict()] for g in groups.values() for it in g]
    text = json.dumps({"flags": flags, "scenes": scenes}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


# ----------------------------------------------------------------------------- the tasks


class Started(NamedTuple):
    """The first item a chunk task yields: it runs, and where (its worker's host and pid)."""

    host: str
    pid: int


class CodeMismatch(RuntimeError):
    """A task's code is not the driver's (the message names both fingerprints)."""


@functools.cache
def task_fingerprint() -> str:
    """The fingerprint of the code this worker process runs (once per process).

    The modules a chunk runs are imported first, so that files changed on disk after this
    process imported them show as other code; a worker process keeps what it imported.
    """
    import rmpc_jax.loop.perception
    import rmpc_jax.planners
    import rmpc_jax.scene  # noqa: F401

    return provenance.fingerprint(provenance.code_version())


def check_code(driver: str) -> None:
    """Refuse to run a chunk on code other than the driver's.

    Raises:
      CodeMismatch: this worker's :func:`task_fingerprint` is not ``driver``.
    """
    mine = task_fingerprint()
    if mine != driver:
        raise CodeMismatch(f"the Ray worker {socket.gethostname()} (pid {os.getpid()}) runs code "
                           f"{mine}, the driver code {driver}: install the driver's code on "
                           "every machine, or ship it (--ship-code)")  # fmt: skip


def chunk_rows(cfg: EvalConfig, method: str, group: list[dict], scenes: Sequence[int],
               key: str, code: str) -> Iterator[Started | dict]:  # fmt: skip
    """A chunk task (a Ray generator): :class:`Started`, then the rows of its episodes.

    Runs in a Ray worker process. The worker keeps the scenes and planners it compiled for
    the study ``key``, and drops them when it is handed another study. Each row comes as
    its batch ends.

    Args:
      cfg: the study (its backend and GPU share settled by :func:`connect`).
      method: the unit's method.
      group: every scene item of the unit's template (the unit's T, batch and planner
        follow from all of them).
      scenes: the chunk's scene indices.
      key: :func:`study_key` of the study.
      code: the driver's code fingerprint (:func:`check_code`).
    """
    faults = json.loads(os.environ.get(FAULTS_ENV) or "{}")
    _fault_before(faults, method, scenes)
    yield Started(socket.gethostname(), os.getpid())
    check_code(code)
    if _WORKER.get("key") != key:
        _WORKER.clear()
        _WORKER.update(key=key, compiled={}, planners={})
    mine = set(scenes)
    todo = [it for it in group if it["scene"] in mine]
    devices = batching.select_devices(cfg.run.devices)
    rows = unit_episodes(cfg, method, group, todo, devices, _WORKER["compiled"],
                         _WORKER["planners"])  # fmt: skip
    _fault_after(faults, method, scenes, 0)
    for n, row in enumerate(rows, 1):
        yield row
        _fault_after(faults, method, scenes, n)


def chunk_list(cfg: EvalConfig, method: str, group: list[dict], scenes: Sequence[int],
               key: str, code: str) -> list[dict]:  # fmt: skip
    """:func:`chunk_rows`'s rows as one list, for Ray Client (``ray://``), which cannot stream."""
    return [r for r in chunk_rows(cfg, method, group, scenes, key, code) if isinstance(r, dict)]


def _runs(pairs, method: str, scenes: Sequence[int]) -> bool:
    """Whether a chunk of ``method`` on ``scenes`` runs one of the ``[method, scene]`` pairs."""
    return any(m == method and s in scenes for m, s in pairs)


def _fault_before(faults: dict, method: str, scenes: Sequence[int]) -> None:
    """:data:`FAULTS_ENV`'s ``raise_on`` and ``exit_on``."""
    if _runs(faults.get("raise_on", ()), method, scenes):
        raise RuntimeError(f"fault injected ({FAULTS_ENV}): raise_on {faults['raise_on']}")
    if _runs(faults.get("exit_on", ()), method, scenes):
        os._exit(1)


def _fault_after(faults: dict, method: str, scenes: Sequence[int], n: int) -> None:
    """:data:`FAULTS_ENV`'s ``kill_after`` and ``wait_after``, after ``n`` rows."""
    if "kill_after" in faults and n == faults["kill_after"][0] and _claim(faults["kill_after"][1]):
        time.sleep(0.5)  # let the rows yielded so far reach the driver
        os._exit(1)
    wait = faults.get("wait_after")
    if wait and n == wait[0] and (wait[2] is None or _runs([wait[2]], method, scenes)):
        import ray

        folder = pathlib.Path(wait[1])
        note = folder / f".{os.getpid()}"  # renamed when whole: a reader sees all of it or none
        note.write_text(json.dumps({"node": ray.get_runtime_context().get_node_id(),
                                    "method": method, "scenes": list(scenes), "sent": n}))  # fmt: skip
        note.rename(folder / str(os.getpid()))
        while not (folder / "go").exists():
            time.sleep(0.1)


def _claim(path: str) -> bool:
    """Create ``path``; False if it exists already (another task claimed it)."""
    try:
        os.close(os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
    except FileExistsError:
        return False
    return True


# ----------------------------------------------------------------------------- the driver


def connect(cfg: EvalConfig) -> EvalConfig:
    """Join the Ray cluster of ``cfg.run.address``, or start a local one, unless Ray is up.

    With no address a new local Ray instance starts (``ray.init(address="local")``), and
    stops when this process ends. ``"auto"``, ``"host:port"`` (a machine of the cluster)
    and ``"ray://host:port"`` (Ray Client) join a running cluster. With ``cfg.run.ship_code``
    the job's ``runtime_env`` ships this checkout's code to the workers
    (:func:`code_runtime_env`).

    Returns:
      ``cfg`` with ``gpus_per_task`` settled (:func:`gpu_share`) and ``backend="auto"``
      resolved for the tasks' machines: ``"mjx"`` for GPU tasks, ``"c"`` for CPU tasks.

    Raises:
      ConfigError: Ray is not installed, there is no cluster at the address, the GPU
        share cannot be had, or the code cannot be shipped (Ray was joined already without
        it, or there is no checkout).
    """
    ray = import_ray()
    if not ray.is_initialized():
        runtime_env = code_runtime_env() if cfg.run.ship_code else None
        client = (cfg.run.address or "").startswith("ray://")
        for attempt in range(1, CLIENT_TRIES + 1 if client else 2):
            try:
                ray.init(address=cfg.run.address or "local", runtime_env=runtime_env)
                break
            except ConnectionError as e:  # e.g. "auto" on a machine that runs no Ray
                if client and attempt < CLIENT_TRIES and "Initialization failure from server" in str(e):
                    print(f"sim_eval: --address {cfg.run.address}: the Ray Client server failed to "
                          f"start this session; trying again ({attempt + 1} of {CLIENT_TRIES}): "
                          f"{str(e).strip().splitlines()[-1]}", file=sys.stderr)  # fmt: skip
                    ray.shutdown()
                    continue
                raise ConfigError(f"--address {cfg.run.address}: cannot join a Ray cluster there "
                                  f"(started with ray start?): {e}") from None  # fmt: skip
    elif cfg.run.ship_code and not ray.get_runtime_context().runtime_env.get("working_dir"):
        raise ConfigError("--ship-code: this process joined Ray already, without the code; "
                          "ship it where it joins: ray.init(runtime_env=cluster.code_runtime_env())")  # fmt: skip
    nodes = [n for n in ray.nodes() if n.get("Alive")]
    node_gpus = max((n["Resources"].get("GPU", 0) for n in nodes), default=0)
    share = gpu_share(cfg.run.gpus_per_task, node_gpus)
    backend = cfg.planner.backend if cfg.planner.backend != "auto" else ("mjx" if share > 0 else "c")
    return cfg.replace(gpus_per_task=share, backend=backend)


@dataclasses.dataclass
class Attempt:
    """One submission of a chunk: its ``number`` (1 for the first) and its Ray reference.

    ``since`` is when it last showed progress (``time.monotonic()``): its submission, its
    :class:`Started`, its last row; ``running`` whether it sent :class:`Started`.
    """

    chunk: Chunk
    number: int
    ref: object
    since: float
    running: bool = False


def run_chunks(cfg: EvalConfig, out: pathlib.Path, groups: Mapping[tuple, list[dict]],
               episodes: store.EpisodeStore, wanted: AbstractSet[tuple[int, str]],
               progress: bool = True, retries: int = MAX_RETRIES,
               runtime_env: Mapping | None = None) -> None:  # fmt: skip
    """Run the episodes of ``wanted`` not yet in ``episodes`` as Ray tasks; append their rows.

    The chunks are submitted at once and Ray schedules them (with Ray Client, as many as
    the cluster runs at once, and the next as one ends). Rows are appended as they arrive,
    in no fixed order. A chunk whose worker died runs again for its scenes left. A chunk
    fails when ``cfg.run.task_timeout`` seconds pass with no row from it, from its start (with
    Ray Client, where a chunk's rows come when it ends, a chunk of B batches may take B
    times this from its submission); ``cfg.run.fail_fast`` stops at the first chunk that fails
    for good, cancelling the others.

    Args:
      cfg: the study, after :func:`connect`.
      out: its folder (named in messages).
      groups: ``{template key: [scene item, ...]}``.
      episodes: the run's store, written by this process alone.
      wanted: the run's ``(scene, method)`` pairs (the progress bar counts these only).
      progress: show a progress bar.
      retries: how often a chunk runs again where its worker process or machine died.
      runtime_env: added to the tasks' ``runtime_env`` (its ``env_vars`` to theirs).

    Raises:
      SystemExit: a chunk failed for good; the message lists every failed chunk (the
        episodes that arrived are kept).
    """
    ray = import_ray()
    from tqdm import tqdm

    units, sizes = [], {}
    for method in cfg.planner.methods:
        for tkey, group in groups.items():
            left = [it["scene"] for it in group if (it["scene"], method) not in episodes.done
                    and (it["scene"], method) in wanted]  # fmt: skip
            if left:
                sizes[method, tkey] = chunk_batch_size(cfg, method, group)
                units.append((method, tkey, left, sizes[method, tkey]))
    resources = ray.cluster_resources()
    slots = task_slots(resources, cfg.run.gpus_per_task)
    chunks = make_chunks(units, slots)
    print(f"sim_eval: writing to {out}; Ray: {len(chunks)} chunks of {len(units)} units, "
          f"{slots} at once ({resources.get('CPU', 0):g} CPUs, {resources.get('GPU', 0):g} GPUs, "
          f"{cfg.run.gpus_per_task:g} GPU per task)", file=sys.stderr)  # fmt: skip
    stream = not _client_mode(ray)
    options = task_options(cfg.run.gpus_per_task)
    extra = dict(runtime_env or {})
    env_vars = {**options["runtime_env"]["env_vars"], **extra.pop("env_vars", {})}
    options["runtime_env"] = {**extra, "env_vars": env_vars}
    task = ray.remote(**options)(chunk_rows if stream else chunk_list)
    key, code = study_key(cfg, groups), provenance.fingerprint(provenance.code_version())
    cfg_ref = ray.put(cfg)
    group_refs = {tkey: ray.put(group) for tkey, group in groups.items()}
    queue, pending = list(chunks), {}  # pending: {ref key: Attempt}

    def submit(chunk, number):
        ref = task.remote(cfg_ref, chunk.method, group_refs[chunk.template], chunk.scenes, key, code)
        pending[_ref_key(ray, ref)] = Attempt(chunk, number, ref, time.monotonic())

    def left_of(chunk):
        return tuple(s for s in chunk.scenes if (s, chunk.method) not in episodes.done)

    bar = tqdm(total=len(wanted), initial=len(episodes.done & wanted), unit="ep",
               desc=f"episodes (Ray, {len(chunks)} chunks)", disable=not progress)  # fmt: skip
    system = system_failures()
    failed, finished, cancelled = [], 0, 0  # failed: [(chunk with its scenes left, why)]
    try:
        while queue or pending:
            while queue and (stream or len(pending) < slots):
                submit(queue.pop(0), 1)
            ready, _ = ray.wait([a.ref for a in pending.values()], num_returns=1, timeout=POLL_S)
            now = time.monotonic()
            for ref in ready:
                a = pending.pop(_ref_key(ray, ref))
                try:
                    got = ray.get(next(a.ref) if stream else a.ref)
                except StopIteration:  # the chunk's generator is done
                    got = None
                except ray.exceptions.RayError as e:
                    scenes, died = left_of(a.chunk), isinstance(e, system)
                    if died and scenes and a.number <= retries:
                        tqdm.write(f"sim_eval: Ray chunk {a.chunk.name()}: {error_line(e)}; "
                                   f"running its {len(scenes)} scenes left again (attempt "
                                   f"{a.number + 1} of {retries + 1})", file=sys.stderr)  # fmt: skip
                        submit(a.chunk._replace(scenes=scenes), a.number + 1)
                    elif scenes:
                        spent = f"retries spent ({a.number} attempts): " if died else ""
                        failed.append((a.chunk._replace(scenes=scenes), spent + error_line(e)))
                    else:  # every row had arrived
                        finished += 1
                    continue
                if stream and got is not None:  # one item; the chunk goes on
                    a.since, a.running = now, True
                    pending[_ref_key(ray, ref)] = a
                    got = [] if isinstance(got, Started) else [got]
                for row in got or []:
                    if episodes.append(row) and store.episode_key(row) in wanted:
                        bar.update(1)
                if stream and got is not None:
                    continue
                finished += 1
                if left_of(a.chunk):  # it ended without them: not to be taken for done
                    failed.append((a.chunk._replace(scenes=left_of(a.chunk)),
                                   "the task ended without their rows"))  # fmt: skip
            for k, a in list(pending.items()):
                if _overdue(a, now, cfg.run.task_timeout, stream, sizes[a.chunk.method, a.chunk.template]):
                    ray.cancel(a.ref, force=True)
                    del pending[k]
                    failed.append((a.chunk._replace(scenes=left_of(a.chunk)),
                                   f"timed out: no row for {cfg.run.task_timeout:g} s; cancelled"))  # fmt: skip
            bar.set_postfix_str(f"{finished}/{len(chunks)} chunks"
                                + (f", {len(failed)} failed" if failed else ""))  # fmt: skip
            if cfg.run.fail_fast and failed and (pending or queue):
                cancelled = len(pending) + len(queue)
                for a in pending.values():
                    ray.cancel(a.ref, force=True)
                pending.clear()
                queue.clear()
    except BaseException:
        for a in pending.values():  # this driver is stopping: so do its tasks
            ray.cancel(a.ref, force=True)
        raise
    finally:
        bar.close()
    if failed:
        lines = "".join(f"\n  {chunk.name()}: {why}" for chunk, why in failed)
        stop = f"; stopped at the first (fail-fast), {cancelled} chunks cancelled" if cancelled else ""
        raise SystemExit(f"sim_eval: {len(failed)} of {len(chunks)} Ray chunks failed{stop}:{lines}\n"
                         f"(finished episodes are kept; rerun with --resume {out})")  # fmt: skip


def _overdue(a: Attempt, now: float, timeout: float, stream: bool, size: int) -> bool:
    """Whether attempt ``a`` of a chunk of batches of ``size`` ran out of time (:func:`run_chunks`)."""
    if stream:
        return a.running and now - a.since > timeout
    return now - a.since > timeout * -(-len(a.chunk.scenes) // size)


def _ref_key(ray, ref) -> str:
    """What identifies a chunk's Ray reference; Ray Client's ``wait`` returns new objects."""
    return (ref.completed() if isinstance(ref, ray.ObjectRefGenerator) else ref).hex()


def error_line(error: BaseException) -> str:
    """``Type: first line`` of a Ray error, or of the study's exception that it carries."""
    import ray

    cause = error.cause if isinstance(error, ray.exceptions.RayTaskError) else None
    error = error if cause is None else cause
    first = next((line.strip() for line in str(error).splitlines() if line.strip()), "")
    return f"{type(error).__name__}: {first}" if first else type(error).__name__


def system_failures() -> tuple:
    """The Ray errors of a worker process or machine that died: the driver retries these."""
    from ray import exceptions as x

    return (x.WorkerCrashedError, x.NodeDiedError, x.LocalRayletDiedError, x.ObjectLostError,
            x.OutOfMemoryError)  # fmt: skip


def _client_mode(ray) -> bool:
    """Whether this process drives the cluster through Ray Client (``ray://``)."""
    from ray.util.client import ray as client

    return client.is_connected()
