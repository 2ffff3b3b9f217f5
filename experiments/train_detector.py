"""Train the segment classifier on the synthetic drop stream: ``python -m experiments.train_detector``.

1. Drops ``--scenes`` scenes (seeds ``--seed-start ...``, inside
   :data:`rmpc_jax.perception.synth.TRAIN_SEEDS`), renders ``--views`` randomised views of
   each and cuts them into labelled segments exactly as the detector does, on
   ``--workers`` processes. The last ``--val-fraction`` of the scenes are kept for
   validation.
2. Trains the PointNet (:mod:`rmpc_jax.perception.model`) with AdamW and a cosine schedule.
3. Writes ``pointnet.npz`` (weights and metadata) and ``train_log.json`` into ``--out``
   (default ``assets/detector``, where :func:`rmpc_jax.perception.recompose` loads it).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing
import pathlib
import time
from typing import TYPE_CHECKING

# The parser reads light constants only, so that --help answers without importing NumPy or
# JAX; they and the perception modules are imported where they are used.
from rmpc_jax.constants import DEFAULT_WEIGHTS, HELDOUT_SEED_START

if TYPE_CHECKING:
    from rmpc_jax.perception import model, segment, synth


def _examples(args: tuple[list[int], synth.DropConfig, segment.SegmentConfig]) -> model.Examples:
    from rmpc_jax.perception import model

    seeds, drop_config, seg_config = args
    return model.collect_examples(seeds, drop_config, seg_config)


def build_dataset(
    seeds: list[int],
    drop_config: synth.DropConfig,
    seg_config: segment.SegmentConfig,
    workers: int,
    chunk: int = 8,
) -> tuple[model.Examples, float]:
    """Labelled segments of the drop scenes of ``seeds``; returns them and scenes/s."""
    from tqdm import tqdm

    from rmpc_jax.perception import model

    chunks = [seeds[i : i + chunk] for i in range(0, len(seeds), chunk)]
    jobs = [(c, drop_config, seg_config) for c in chunks]
    parts = []
    t0 = time.perf_counter()
    bar = tqdm(total=len(seeds), desc="drop scenes", unit="scene")
    if workers > 1:
        # spawn: the parent has JAX's threads running, which fork does not copy safely.
        with multiprocessing.get_context("spawn").Pool(workers) as pool:
            for c, part in zip(chunks, pool.imap(_examples, jobs)):
                parts.append(part)
                bar.update(len(c))
    else:
        for c, job in zip(chunks, jobs):
            parts.append(_examples(job))
            bar.update(len(c))
    bar.close()
    return model.Examples.concatenate(parts), len(seeds) / (time.perf_counter() - t0)


def accuracy(params: dict, examples: model.Examples, batch: int = 512) -> dict:
    """Category and rest accuracy of ``params`` on ``examples`` (deterministic points)."""
    import jax
    import numpy as np

    from rmpc_jax.perception import model

    fn = jax.jit(model.apply_batch)
    cats, rests = [], []
    for a in range(0, len(examples), batch):
        idx = np.arange(a, min(a + batch, len(examples)))
        pts = examples.canonical[idx, : model.NET_POINTS].astype(np.float32)
        c, r = fn(params, pts, examples.feats[idx])
        cats.append(np.argmax(c, axis=1))
        rests.append(np.argmax(r, axis=1))
    cat = np.concatenate(cats)
    rest = np.concatenate(rests)
    valid = examples.rest >= 0
    return {
        "category_accuracy": float(np.mean(cat == examples.category)),
        "rest_accuracy": float(np.mean(rest[valid] == examples.rest[valid])),
        "segments": len(examples),
    }


def train(
    train_set: model.Examples,
    val_set: model.Examples,
    steps: int,
    batch: int,
    lr: float,
    seed: int,
    eval_every: int = 500,
) -> tuple[dict, list[dict]]:
    """Train from scratch; returns the parameters and a log of (step, loss, val accuracy)."""
    import jax
    import numpy as np
    import optax
    from tqdm import tqdm

    from rmpc_jax.perception import model

    key = jax.random.PRNGKey(seed)
    params = model.init_params(key)
    schedule = optax.warmup_cosine_decay_schedule(0.0, lr, min(200, steps // 10), steps, lr * 0.02)
    optimizer = optax.adamw(schedule, weight_decay=1e-4)
    opt_state = optimizer.init(params)
    step_fn = jax.jit(model.make_train_step(optimizer))
    rng = np.random.default_rng(seed)
    log, losses = [], []
    bar = tqdm(range(steps), desc="train", unit="step")
    for i in bar:
        idx = rng.integers(0, len(train_set), batch)
        params, opt_state, loss = step_fn(params, opt_state, model.sample_batch(train_set, idx, rng))
        losses.append(float(loss))
        if (i + 1) % eval_every == 0 or i + 1 == steps:
            acc = accuracy(params, val_set) if len(val_set) else {}
            entry = {"step": i + 1, "loss": float(np.mean(losses[-eval_every:])), **acc}
            log.append(entry)
            bar.set_postfix(loss=f"{entry['loss']:.3f}",
                            val_cat=f"{acc.get('category_accuracy', float('nan')):.3f}")
    return params, log


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenes", type=int, default=1500, help="drop scenes to generate")
    p.add_argument("--views", type=int, default=3, help="camera views per scene")
    p.add_argument("--seed-start", type=int, default=0, help="first scene seed (training range)")
    p.add_argument("--val-fraction", type=float, default=0.05)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--steps", type=int, default=4000)
    p.add_argument("--batch", type=int, default=128)
    p.add_argument("--lr", type=float, default=2e-3)
    p.add_argument("--seed", type=int, default=0, help="initialisation and batching seed")
    p.add_argument("--out", type=pathlib.Path, default=DEFAULT_WEIGHTS.parent)
    p.add_argument("--cache", type=pathlib.Path, default=None,
                   help="optional .npz to save the generated segments to / load them from")
    args = p.parse_args(argv)
    import numpy as np

    from rmpc_jax.perception import model, segment, synth

    if args.scenes < 1:
        raise ValueError(f"--scenes: must be >= 1, got {args.scenes}")
    seeds = list(range(args.seed_start, args.seed_start + args.scenes))
    if seeds and seeds[-1] >= HELDOUT_SEED_START:
        raise ValueError(f"--seed-start: training seeds must stay below {HELDOUT_SEED_START}")
    drop_config = dataclasses.replace(synth.DropConfig(), views=args.views)
    seg_config = segment.SegmentConfig()
    t0 = time.perf_counter()
    if args.cache is not None and args.cache.exists():
        with np.load(args.cache) as z:
            examples = model.Examples(**{f.name: z[f.name] for f in dataclasses.fields(model.Examples)})
        rate = float("nan")
    else:
        examples, rate = build_dataset(seeds, drop_config, seg_config, args.workers)
        if args.cache is not None:
            np.savez(args.cache, **dataclasses.asdict(examples))
    t_data = time.perf_counter() - t0
    n_val = int(round(args.val_fraction * args.scenes))
    val_seeds = set(seeds[len(seeds) - n_val :])
    is_val = np.isin(examples.seed, list(val_seeds))
    train_set, val_set = examples.take(np.flatnonzero(~is_val)), examples.take(np.flatnonzero(is_val))
    print(f"{len(train_set)} training and {len(val_set)} validation segments "
          f"({rate:.1f} scenes/s, {t_data:.0f} s)")

    t1 = time.perf_counter()
    params, log = train(train_set, val_set, args.steps, args.batch, args.lr, args.seed)
    t_train = time.perf_counter() - t1
    meta = {
        "categories": list(synth.CATEGORIES),
        "point_widths": list(model.POINT_WIDTHS),
        "head_widths": list(model.HEAD_WIDTHS),
        "net_points": model.NET_POINTS,
        "train_seeds": [seeds[0], seeds[len(seeds) - n_val - 1]],
        "val_seeds": [seeds[len(seeds) - n_val], seeds[-1]] if n_val else [],
        "views": args.views,
        "steps": args.steps,
        "batch": args.batch,
        "lr": args.lr,
        "seed": args.seed,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    model.save(args.out / DEFAULT_WEIGHTS.name, params, meta)
    summary = {
        **meta,
        "segments_train": len(train_set),
        "segments_val": len(val_set),
        "data_seconds": t_data,
        "scenes_per_second": rate,
        "train_seconds": t_train,
        "log": log,
        "final": log[-1] if log else {},
    }
    (args.out / "train_log.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary["final"]))
    print(f"wrote {args.out / DEFAULT_WEIGHTS.name} "
          f"(data {t_data:.0f} s, training {t_train:.0f} s)")


if __name__ == "__main__":
    main()
