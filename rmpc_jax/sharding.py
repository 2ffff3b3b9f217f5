"""Placing batched pytrees on several devices with ``jax.sharding`` (one mesh axis).

A batch of independent problems (S scenes, or K samples of one look-ahead) is split along
its leading axis over a one-axis ``jax.sharding.Mesh`` with ``NamedSharding``; inputs shared
by the whole batch are replicated. A jitted ``vmap`` over that axis is then partitioned by
XLA, each device running its share with no communication. On several hosts, call
``jax.distributed.initialize()`` first and pass ``jax.devices()`` (every host's devices).
"""

from __future__ import annotations

import jax
import numpy as np


def _mesh(devices, axis: str):
    from jax.sharding import Mesh

    return Mesh(np.array(list(devices)), (axis,))


def shard_leading(tree, devices, axis: str, what: str):
    """Place ``tree`` (leaves with a common leading axis) split along it across ``devices``.

    Args:
      tree: pytree whose leaves share a leading batch axis.
      devices: the devices to split over.
      axis: mesh axis name (``"s"`` scenes, ``"k"`` samples).
      what: how an error names the batch, e.g. ``"scenes: S"``.

    Raises:
      ValueError: if the batch size is not a multiple of the device count.
    """
    from jax.sharding import NamedSharding, PartitionSpec

    mesh = _mesh(devices, axis)
    n = jax.tree_util.tree_leaves(tree)[0].shape[0]
    if n % mesh.size:
        raise ValueError(f"{what} = {n} is not a multiple of the {mesh.size} devices")

    def put(x):
        return jax.device_put(x, NamedSharding(mesh, PartitionSpec(axis, *[None] * (x.ndim - 1))))

    return jax.tree_util.tree_map(put, tree)


def replicate(tree, devices, axis: str):
    """A copy of ``tree`` on every one of ``devices`` (inputs shared by the whole batch).

    ``axis`` names the mesh as in :func:`shard_leading`, so that both place on one mesh.
    """
    from jax.sharding import NamedSharding, PartitionSpec

    sharding = NamedSharding(_mesh(devices, axis), PartitionSpec())
    return jax.tree_util.tree_map(lambda x: jax.device_put(x, sharding), tree)
