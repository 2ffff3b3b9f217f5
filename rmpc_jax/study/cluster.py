"""A study on a Ray cluster: chunks of its units as Ray tasks, their rows streamed to the driver.

``sim_eval --cluster ray`` hands the episodes to Ray (https://docs.ray.io), which schedules
the tasks over the cluster's machines, retries those whose worker died and hands each one
its share of a GPU. Nothing here schedules: the driver submits every chunk at once.

* :func:`connect` joins the cluster at ``--address`` (or starts a local Ray instance) and
  settles each task's GPU share and ``--backend auto`` for the machines the tasks run on.
* :func:`make_chunks` splits the units (one per (method, template)) into chunks of scenes
  of one unit when the cluster has more task slots than there are units; a chunk is whole
  batches of its unit, so that it batches as the unit does in one process.
* :func:`chunk_rows` is a task: a Ray generator that runs one chunk in a worker process and
  yields each episode's row as its batch ends. A worker process keeps the planners it
  compiled (:data:`_WORKER`), so that several chunks of one unit compile it once.
* :func:`run_chunks` is the driver: it appends each row to the run's
  :class:`~rmpc_jax.study.store.EpisodeStore` as it arrives, so the workers need no shared
  filesystem. The store keeps every (scene, method) pair once, whatever a retried chunk
  sends again.

Ray is an optional dependency (``pip install -e ".[cluster]"``): it is imported inside the
functions that use it, never when this module is imported.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import pathlib
import sys
import time
from collections.abc import Iterator, Mapping, Sequence
from collections.abc import Set as AbstractSet
from typing import NamedTuple

from rmpc_jax.study import batching, store
from rmpc_jax.study.config import ConfigError, EvalConfig
from rmpc_jax.study.units import unit_episodes

EXTRA = 'pip install -e ".[cluster]"'
MAX_RETRIES = 3  # Ray runs a chunk again this often when its worker process or machine dies
DEFAULT_GPU_SHARE = 0.25  # four chunks share a GPU unless --gpus-per-task says otherwise
GPU_MEMORY = 0.9  # of a GPU, split among the tasks that share it (XLA_PYTHON_CLIENT_MEM_FRACTION)
# Fault injection for tests: "N:PATH" makes the first task to yield N rows kill its own
# worker process (os._exit) after creating PATH; no later task does, since PATH exists.
KILL_AFTER_ENV = "RMPC_JAX_CLUSTER_KILL_AFTER"
# The driver's environment variables that travel to the tasks (they run on other machines).
FORWARDED_ENV = ("XLA_FLAGS", "XLA_PYTHON_CLIENT_MEM_FRACTION", "JAX_COMPILATION_CACHE_DIR",
                 KILL_AFTER_ENV)  # fmt: skip
# EvalConfig fields that only schedule a run; the rest (and the scenes) key a worker's cache.
SCHEDULING = ("out", "resume", "workers", "part", "cluster", "address", "gpus_per_task", "quick",
              "allow_code_change")  # fmt: skip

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
    """How many tasks the cluster runs at once: one CPU each, and ``gpus_per_task``."""
    slots = int(resources.get("CPU", 0))
    if gpus_per_task > 0:
        slots = min(slots, int(resources.get("GPU", 0) / gpus_per_task + 1e-9))
    return max(1, slots)


def task_options(gpus_per_task: float, env: Mapping[str, str] | None = None) -> dict:
    """``ray.remote`` options of a chunk task.

    One CPU and ``gpus_per_task`` of a GPU; a worker's system failure is retried
    :data:`MAX_RETRIES` times, an exception in the study's code is not (it would fail again).
    CPU tasks reuse their worker process, and with it its compiled planners; a GPU task's
    process ends with the task (Ray's default for GPU tasks: its JAX stays on the GPU it
    started on, which a later task may not be given). Tasks sharing a GPU split
    :data:`GPU_MEMORY` of it instead of each preallocating most of it; a CPU task's JAX
    runs on the CPU (``JAX_PLATFORMS=cpu``), so that on a GPU host it takes no GPU memory.

    Args:
      gpus_per_task: the GPU share (0: CPU tasks).
      env: the driver's environment (default ``os.environ``); :data:`FORWARDED_ENV` travel.
    """
    env = os.environ if env is None else env
    env_vars = {k: env[k] for k in FORWARDED_ENV if k in env}
    if 0 < gpus_per_task < 1:
        env_vars.setdefault("XLA_PYTHON_CLIENT_MEM_FRACTION", f"{GPU_MEMORY * gpus_per_task:.3f}")
    if gpus_per_task == 0:
        env_vars["JAX_PLATFORMS"] = "cpu"
    return {"num_cpus": 1, "num_gpus": gpus_per_task, "max_retries": MAX_RETRIES,
            "retry_exceptions": False, "max_calls": 1 if gpus_per_task > 0 else 0,
            "runtime_env": {"env_vars": env_vars}}  # fmt: skip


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

    nd = cfg.devices or 1
    nv = 0
    if not cfg.gpus_per_task:
        xml = scene_mjcf(group[0]["obj"], "planar", posed=False, keyframe=False,
                         table_friction=cfg.table_friction)  # fmt: skip
        nv = mujoco.MjModel.from_xml_string(xml).nv
    return batching.batch_size(cfg, method, len(group), nv, nd, cpu=not cfg.gpus_per_task)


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


def chunk_rows(cfg: EvalConfig, method: str, group: list[dict], scenes: Sequence[int],
               key: str) -> Iterator[dict]:  # fmt: skip
    """A chunk task (a Ray generator): the rows of its episodes, each as its batch ends.

    Runs in a Ray worker process. The worker keeps the scenes and planners it compiled for
    the study ``key``, and drops them when it is handed another study.

    Args:
      cfg: the study (its backend and GPU share settled by :func:`connect`).
      method: the unit's method.
      group: every scene item of the unit's template (the unit's T, batch and planner
        follow from all of them).
      scenes: the chunk's scene indices.
      key: :func:`study_key` of the study.
    """
    if _WORKER.get("key") != key:
        _WORKER.clear()
        _WORKER.update(key=key, compiled={}, planners={})
    mine = set(scenes)
    todo = [it for it in group if it["scene"] in mine]
    devices = batching.select_devices(cfg.devices)
    kill = _kill_after()
    rows = unit_episodes(cfg, method, group, todo, devices, _WORKER["compiled"],
                         _WORKER["planners"])  # fmt: skip
    for n, row in enumerate(rows, 1):
        yield row
        if kill is not None and n == kill[0] and _claim(kill[1]):
            time.sleep(0.5)  # let the rows yielded so far reach the driver
            os._exit(1)


def chunk_list(cfg: EvalConfig, method: str, group: list[dict], scenes: Sequence[int],
               key: str) -> list[dict]:  # fmt: skip
    """:func:`chunk_rows` as one list, for Ray Client (``ray://``), which cannot stream."""
    return list(chunk_rows(cfg, method, group, scenes, key))


def _kill_after() -> tuple[int, str] | None:
    """``(N, PATH)`` of :data:`KILL_AFTER_ENV`, or None."""
    spec = os.environ.get(KILL_AFTER_ENV)
    if not spec:
        return None
    n, path = spec.split(":", 1)
    return int(n), path


def _claim(path: str) -> bool:
    """Create ``path``; False if it exists already (another task claimed it)."""
    try:
        os.close(os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
    except FileExistsError:
        return False
    return True


# ----------------------------------------------------------------------------- the driver


def connect(cfg: EvalConfig) -> EvalConfig:
    """Join the Ray cluster of ``cfg.address``, or start a local one, unless Ray is up.

    With no address a new local Ray instance starts (``ray.init(address="local")``), and
    stops when this process ends. ``"auto"``, ``"host:port"`` (a machine of the cluster)
    and ``"ray://host:port"`` (Ray Client) join a running cluster.

    Returns:
      ``cfg`` with ``gpus_per_task`` settled (:func:`gpu_share`) and ``backend="auto"``
      resolved for the tasks' machines: ``"mjx"`` for GPU tasks, ``"c"`` for CPU tasks.

    Raises:
      ConfigError: Ray is not installed, there is no cluster at the address, or the GPU
        share cannot be had.
    """
    ray = import_ray()
    if not ray.is_initialized():
        try:
            ray.init(address=cfg.address or "local")
        except ConnectionError as e:  # e.g. "auto" on a machine that runs no Ray
            raise ConfigError(f"--address {cfg.address}: cannot join a Ray cluster there "
                              f"(started with ray start?): {e}") from None  # fmt: skip
    nodes = [n for n in ray.nodes() if n.get("Alive")]
    node_gpus = max((n["Resources"].get("GPU", 0) for n in nodes), default=0)
    share = gpu_share(cfg.gpus_per_task, node_gpus)
    backend = cfg.backend if cfg.backend != "auto" else ("mjx" if share > 0 else "c")
    return dataclasses.replace(cfg, gpus_per_task=share, backend=backend)


def run_chunks(cfg: EvalConfig, out: pathlib.Path, groups: Mapping[tuple, list[dict]],
               episodes: store.EpisodeStore, wanted: AbstractSet[tuple[int, str]],
               progress: bool = True) -> None:  # fmt: skip
    """Run the episodes of ``wanted`` not yet in ``episodes`` as Ray tasks; append their rows.

    Every chunk is submitted at once and Ray schedules them. Rows are appended as they
    arrive, in no fixed order; the store refuses a pair it holds already (a retried chunk
    runs again from its first scene).

    Args:
      cfg: the study, after :func:`connect`.
      out: its folder (named in messages).
      groups: ``{template key: [scene item, ...]}``.
      episodes: the run's store, written by this process alone.
      wanted: the run's ``(scene, method)`` pairs (the progress bar counts these only).
      progress: show a progress bar.

    Raises:
      SystemExit: a chunk failed for good (the episodes that arrived are kept).
    """
    ray = import_ray()
    from tqdm import tqdm

    units = []
    for method in cfg.methods:
        for tkey, group in groups.items():
            left = [it["scene"] for it in group if (it["scene"], method) not in episodes.done
                    and (it["scene"], method) in wanted]  # fmt: skip
            if left:
                units.append((method, tkey, left, chunk_batch_size(cfg, method, group)))
    resources = ray.cluster_resources()
    slots = task_slots(resources, cfg.gpus_per_task)
    chunks = make_chunks(units, slots)
    print(f"sim_eval: writing to {out}; Ray: {len(chunks)} chunks of {len(units)} units, "
          f"{slots} at once ({resources.get('CPU', 0):g} CPUs, {resources.get('GPU', 0):g} GPUs, "
          f"{cfg.gpus_per_task:g} GPU per task)", file=sys.stderr)  # fmt: skip
    stream = not _client_mode(ray)
    task = ray.remote(**task_options(cfg.gpus_per_task))(chunk_rows if stream else chunk_list)
    key = study_key(cfg, groups)
    cfg_ref = ray.put(cfg)
    group_refs = {tkey: ray.put(group) for tkey, group in groups.items()}
    pending = [task.remote(cfg_ref, c.method, group_refs[c.template], c.scenes, key) for c in chunks]
    of = {id(p): c for p, c in zip(pending, chunks)}
    bar = tqdm(total=len(wanted), initial=len(episodes.done & wanted), unit="ep",
               desc=f"episodes (Ray, {len(chunks)} chunks)", disable=not progress)  # fmt: skip
    failed, finished = [], 0
    try:
        while pending:
            (ready,), pending = ray.wait(pending, num_returns=1)
            try:
                got = ray.get(next(ready) if stream else ready)
            except StopIteration:  # the chunk's generator is done
                finished += 1
                bar.set_postfix_str(f"{finished}/{len(chunks)} chunks")
                continue
            except ray.exceptions.RayError as e:  # retries spent, or the study's code raised
                failed.append((of[id(ready)], e))
                continue
            for row in [got] if stream else got:
                if episodes.append(row) and store.episode_key(row) in wanted:
                    bar.update(1)
            if stream:
                pending.append(ready)
            else:
                finished += 1
    except BaseException:
        for p in pending:  # this driver is stopping: so do its tasks
            ray.cancel(p, force=True)
        raise
    finally:
        bar.close()
    if failed:
        chunk, error = failed[0]
        raise SystemExit(f"sim_eval: {len(failed)} of {len(chunks)} Ray chunks failed, the first "
                         f"({chunk.method}, scenes {list(chunk.scenes)}) with\n{error}\n"
                         f"(finished episodes are kept; rerun with --resume {out})")  # fmt: skip


def _client_mode(ray) -> bool:
    """Whether this process drives the cluster through Ray Client (``ray://``)."""
    from ray.util.client import ray as client

    return client.is_connected()
