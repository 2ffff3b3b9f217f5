"""A small PointNet that classifies a canonical segment: category and resting orientation.

Input: a segment's M canonical points (centred on its bounding box, turned to its
principal axes, heights above the table kept; metric, so size tells categories apart)
and four global features (principal-axis extents, top height, log point count). A shared
per-point MLP, a max-pool over the points, and a head MLP give two sets of logits: the
category (C = 12) and the rest (upright / side).

Parameters are a plain pytree (a dict of arrays), trained with optax on segments made by
:func:`rmpc_jax.perception.segment.segment_cloud` from the synthetic drop scenes, and
saved as ``.npz``. :func:`apply` is written for one segment; :func:`apply_batch` is its
``vmap``.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
from collections.abc import Iterable

import jax
import jax.numpy as jnp
import numpy as np
import optax

from rmpc_jax import library
from rmpc_jax.perception import segment, synth, views

NUM_CATEGORIES = len(synth.CATEGORIES)
NET_POINTS = 128  # M points the network reads (a random subset of the segment's samples)
COORD_SCALE = 0.1  # m: coordinates are divided by this
POINT_WIDTHS = (32, 64, 128)
HEAD_WIDTHS = (128, 64)
NUM_FEATURES = 4


def features(extent: np.ndarray, count: np.ndarray) -> np.ndarray:
    """Global features (S, 4) of segments with ``extent`` (S, 3) and ``count`` (S,) points.

    They are the principal-axis extents and the top height over ``COORD_SCALE``, and the
    log point count over 5.
    """
    return np.concatenate(
        [extent / COORD_SCALE, np.log(np.maximum(count, 1))[:, None] / 5.0], axis=1
    ).astype(np.float32)


def init_params(
    key: jax.Array,
    point_widths: tuple[int, ...] = POINT_WIDTHS,
    head_widths: tuple[int, ...] = HEAD_WIDTHS,
) -> dict:
    """He-initialised parameters: ``point{i}``/``head{i}`` weight and bias arrays."""
    params = {}
    dims = (3, *point_widths)
    keys = jax.random.split(key, len(dims) + len(head_widths) + 1)
    for i, (a, b) in enumerate(zip(dims[:-1], dims[1:])):
        params[f"point{i}_w"] = jax.random.normal(keys[i], (a, b)) * jnp.sqrt(2.0 / a)
        params[f"point{i}_b"] = jnp.zeros((b,))
    hdims = (point_widths[-1] + NUM_FEATURES, *head_widths, NUM_CATEGORIES + len(library.RESTS))
    for i, (a, b) in enumerate(zip(hdims[:-1], hdims[1:])):
        params[f"head{i}_w"] = jax.random.normal(keys[len(dims) + i], (a, b)) * jnp.sqrt(2.0 / a)
        params[f"head{i}_b"] = jnp.zeros((b,))
    return params


def _layers(params: dict, prefix: str) -> list[tuple[jax.Array, jax.Array]]:
    n = sum(1 for k in params if k.startswith(prefix) and k.endswith("_w"))
    return [(params[f"{prefix}{i}_w"], params[f"{prefix}{i}_b"]) for i in range(n)]


def apply(params: dict, points: jax.Array, feats: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Logits of one segment.

    Args:
      params: network parameters.
      points: (M, 3) canonical points (m).
      feats: (4,) global features from :func:`features`.

    Returns:
      category logits (C,) and rest logits (2,).
    """
    h = points / COORD_SCALE
    for w, b in _layers(params, "point"):
        h = jax.nn.relu(h @ w + b[None, :])
    g = jnp.concatenate([jnp.max(h, axis=0), feats])
    head = _layers(params, "head")
    for w, b in head[:-1]:
        g = jax.nn.relu(g @ w + b)
    w, b = head[-1]
    out = g @ w + b
    return out[:NUM_CATEGORIES], out[NUM_CATEGORIES:]


apply_batch = jax.vmap(apply, in_axes=(None, 0, 0))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Batch:
    """B training segments.

    Attributes:
      points: (B, M, 3) canonical points.
      feats: (B, 4) global features.
      category: (B,) int category index.
      rest: (B,) int rest index (0 upright, 1 side, -1: not a scene rest, ignored).
    """

    points: jax.Array
    feats: jax.Array
    category: jax.Array
    rest: jax.Array


def loss_fn(params: dict, batch: Batch) -> jax.Array:
    """Mean cross-entropy of the category plus that of the rest (where defined)."""
    cat, rest = apply_batch(params, batch.points, batch.feats)
    l_cat = optax.softmax_cross_entropy_with_integer_labels(cat, batch.category)
    valid = batch.rest >= 0
    l_rest = optax.softmax_cross_entropy_with_integer_labels(rest, jnp.maximum(batch.rest, 0))
    l_rest = jnp.sum(jnp.where(valid, l_rest, 0.0)) / jnp.maximum(jnp.sum(valid), 1)
    return jnp.mean(l_cat) + l_rest


def make_train_step(optimizer: optax.GradientTransformation):
    """A pure ``step(params, opt_state, batch) -> (params, opt_state, loss)``; jit it."""

    def step(params, opt_state, batch: Batch):
        loss, grads = jax.value_and_grad(loss_fn)(params, batch)
        updates, opt_state = optimizer.update(grads, opt_state, params)
        return optax.apply_updates(params, updates), opt_state, loss

    return step


# --------------------------------------------------------------------------- data


@dataclasses.dataclass(frozen=True)
class Examples:
    """Labelled segments (E of them) for training and evaluation.

    Attributes:
      canonical: (E, Ms, 3) float16 canonical points (Ms = the segmenter's num_points).
      feats: (E, 4) float32 global features.
      category: (E,) int8 category index of the segment's majority object.
      rest: (E,) int8 index into ``library.RESTS``, -1 when the object rests in no scene
        orientation.
      purity: (E,) float32 fraction of the segment's points on that object.
      seed: (E,) int64 scene seed.
    """

    canonical: np.ndarray
    feats: np.ndarray
    category: np.ndarray
    rest: np.ndarray
    purity: np.ndarray
    seed: np.ndarray

    def __len__(self) -> int:
        return len(self.category)

    @staticmethod
    def concatenate(parts: Iterable[Examples]) -> Examples:
        """Join example sets."""
        parts = list(parts)
        return Examples(*(np.concatenate([getattr(p, f.name) for p in parts])
                          for f in dataclasses.fields(Examples)))

    def take(self, idx: np.ndarray) -> Examples:
        """A subset."""
        return Examples(*(getattr(self, f.name)[idx] for f in dataclasses.fields(Examples)))


def label_segments(
    sample: views.SynthSample, config: segment.SegmentConfig = segment.SegmentConfig()
) -> Examples:
    """Segment a synthetic view the way the detector does and label each segment.

    Segments with no object points (table noise) are left out; each other segment gets
    the category and rest of the object most of its points lie on.
    """
    seg = segment.segment_cloud(sample.points, config)
    cats, rests, purity, keep = [], [], [], []
    for i, mem in enumerate(seg.members):
        lab = sample.point_object[mem]
        lab = lab[lab >= 0]
        if len(lab) < 0.5 * len(mem):
            continue
        counts = np.bincount(lab)
        k = int(np.argmax(counts))
        obj = sample.objects[k]
        cats.append(synth.CATEGORIES.index(obj.category))
        rests.append(library.RESTS.index(obj.rest) if obj.rest in library.RESTS else -1)
        purity.append(counts[k] / len(mem))
        keep.append(i)
    keep = np.asarray(keep, np.int64)
    return Examples(
        seg.canonical[keep].astype(np.float16),
        features(seg.extent[keep], seg.count[keep]),
        np.asarray(cats, np.int8),
        np.asarray(rests, np.int8),
        np.asarray(purity, np.float32),
        np.full(len(keep), sample.seed, np.int64),
    )


def collect_examples(
    seeds: Iterable[int],
    drop_config: synth.DropConfig = synth.DropConfig(),
    seg_config: segment.SegmentConfig = segment.SegmentConfig(),
) -> Examples:
    """Labelled segments of every view of the drop scenes of ``seeds``."""
    parts = []
    for seed in seeds:
        scene = synth.make_drop_scene(seed, drop_config)
        for v in range(drop_config.views):
            parts.append(label_segments(views.render_view(scene, v, drop_config, False), seg_config))
    return Examples.concatenate(parts)


def sample_batch(examples: Examples, idx: np.ndarray, rng: np.random.Generator) -> Batch:
    """A training batch: M random points of each segment and random mirror flips.

    Every library shape is mirror-symmetric, and the principal axes' signs are arbitrary,
    so flipping the canonical x and y axes independently is a free augmentation.
    """
    b = len(idx)
    ms = examples.canonical.shape[1]
    pick = np.argsort(rng.random((b, ms)), axis=1)[:, :NET_POINTS]
    pts = np.take_along_axis(examples.canonical[idx], pick[..., None], axis=1).astype(np.float32)
    flip = np.where(rng.random((b, 1, 3)) < 0.5, -1.0, 1.0).astype(np.float32)
    flip[..., 2] = 1.0
    return Batch(
        jnp.asarray(pts * flip),
        jnp.asarray(examples.feats[idx]),
        jnp.asarray(examples.category[idx].astype(np.int32)),
        jnp.asarray(examples.rest[idx].astype(np.int32)),
    )


# --------------------------------------------------------------------------- I/O


def save(path: str | pathlib.Path, params: dict, meta: dict) -> None:
    """Write parameters and a JSON-able ``meta`` dict to an ``.npz`` file."""
    arrays = {k: np.asarray(v, np.float32) for k, v in params.items()}
    np.savez_compressed(path, __meta__=np.array(json.dumps(meta)), **arrays)


def load(path: str | pathlib.Path) -> tuple[dict, dict]:
    """Read ``(params, meta)`` written by :func:`save`."""
    path = pathlib.Path(path)
    if not path.exists():
        raise FileNotFoundError(
            f"{path} is missing; train the detector with `python -m experiments.train_detector`"
        )
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["__meta__"]))
        params = {k: jnp.asarray(z[k]) for k in z.files if k != "__meta__"}
    if meta.get("categories") != list(synth.CATEGORIES):
        raise ValueError(f"{path.name}: trained for other categories {meta.get('categories')}")
    return params, meta
