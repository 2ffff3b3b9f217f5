"""How a study batches its scenes: the devices, and the scenes of one batched call.

A unit of the study (one method on one template, :mod:`rmpc_jax.study.units`) runs its
scenes in batches of one fixed size, :func:`batch_size`: it follows from the unit's full
scene count, ``--batch``, the devices and, on CPU hosts, a cap (:func:`cpu_cap`), never from
how many of its scenes a resumed run has left, so that a resumed run, every ``--workers``
layout and every ``--cluster ray`` chunk (:mod:`rmpc_jax.study.cluster`) compiles the same
shapes as an uninterrupted one.
"""

from __future__ import annotations

import sys

from rmpc_jax.study.config import SAMPLED, ConfigError, EvalConfig


def select_devices(devices: int | None) -> list:
    """The local devices to shard batches over: ``devices`` of them (None: 1; 0: all).

    Raises:
      ConfigError: more devices requested than there are.
    """
    import jax

    local = jax.local_devices()
    if devices:
        if devices > len(local):
            raise ConfigError(f"--devices: {devices} requested, {len(local)} available")
        return local[:devices]
    return local if devices == 0 else local[:1]


def cpu_cap(size: int, method: str, samples: int, nv: int, nd: int, backend: str = "mjx") -> int:
    """Cap a CPU batch of scenes so that jaxlib 0.10's LAPACK kernels run inline.

    Larger batched factorizations can deadlock XLA:CPU's thread pool (docs/benchmarks.md).

    Args:
      size: the batch size asked for (scenes).
      method: the method (sampled methods roll out K per scene).
      samples: look-ahead rollouts per scene of a sampled method (K; K G for robust rmpc).
      nv: degrees of freedom of the scene's model.
      nd: devices the batch is split over (the cap stays a multiple of it).
      backend: the look-ahead's physics; with ``"c"`` the K samples step in C MuJoCo, and
        only the world's S scenes factorize in XLA.
    """
    from rmpc_jax.physics.rollout import cpu_safe_batch

    per_scene = samples if method in SAMPLED and backend == "mjx" else 1
    cap = max(nd, cpu_safe_batch(nv) // per_scene // nd * nd)
    if size > cap:
        print(f"sim_eval: {method}: batch {size} -> {cap} scenes on CPU (K = {per_scene}, "
              f"nv = {nv}: larger batches can deadlock jaxlib 0.10's LAPACK kernels)",
              file=sys.stderr)  # fmt: skip
        return cap
    return size


def unit_batch_size(scenes: int, batch: int, nd: int) -> int:
    """Scenes per batched call of a unit of ``scenes`` scenes (before the CPU cap).

    ``batch`` scenes (0: all), at most the unit's, rounded up to a multiple of the ``nd``
    devices. It depends on the unit's full scene count only, so that a resumed run batches
    as an uninterrupted one did.
    """
    size = scenes if batch == 0 else min(batch, scenes)
    return -(-size // nd) * nd


def batch_size(cfg: EvalConfig, method: str, scenes: int, nv: int, nd: int, cpu: bool) -> int:
    """Scenes per batched call of a unit: :func:`unit_batch_size`, capped on CPU hosts.

    Args:
      cfg: the study (``batch``, ``samples``, ``variants``, ``backend``).
      method: the unit's method.
      scenes: the unit's full scene count.
      nv: degrees of freedom of the unit's model.
      nd: devices each batch is split over.
      cpu: the batch runs on CPU devices (:func:`cpu_cap` applies).
    """
    size = unit_batch_size(scenes, cfg.run.batch, nd)
    if cpu:
        rollouts = cfg.planner.samples * (cfg.planner.variants if method == "rmpc" else 1)
        size = cpu_cap(size, method, rollouts, nv, nd, cfg.planner.backend)
    return size
