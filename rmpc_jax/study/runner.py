"""Worker processes of a study: share the (method, template) units, run them, watch them.

A study's work comes in units, one per (method, template): each unit compiles once and then
runs all its scenes. ``--workers P`` starts P copies of the study's command, each told its
part ``I/P`` and the folder to resume; :func:`assign_units` gives every part the same
answer, so that the parts split the units without talking to each other. A resumed study
shares what is left of each unit (:func:`units_left`, :func:`worker_command`). The parts append
to one ``episodes.jsonl`` (:class:`rmpc_jax.study.store.EpisodeStore`), and a unit's
episodes do not depend on which part runs it (:mod:`rmpc_jax.study.evaluate`).
"""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from collections.abc import Set as AbstractSet
from typing import Any

from rmpc_jax.study.store import EPISODES, EpisodeStore

COMPILE_COST = 40  # one compilation costs about as much as this many episodes


def assign_units(units: Sequence[tuple], parts: int) -> list[int]:
    """Share ``(method, template, scene count)`` units among ``parts`` processes.

    Longest-processing-time-first: each unit, largest first, goes to the least loaded part;
    a unit costs one compilation plus its episodes, and nothing when it has none left.
    Deterministic, so that every worker computes the same assignment.

    Returns:
      The part of each unit, in the order of ``units``.
    """
    load = [0] * parts
    owner = [0] * len(units)
    for u in sorted(range(len(units)), key=lambda u: (-units[u][2], u)):
        k = min(range(parts), key=lambda i: (load[i], i))
        owner[u] = k
        load[k] += (COMPILE_COST + units[u][2]) if units[u][2] else 0
    return owner


def units_left(units: Sequence[tuple], scenes: Mapping[Any, Sequence[int]],
               done: AbstractSet[tuple[int, str]]) -> list[tuple]:  # fmt: skip
    """``(method, template, count)`` units with the count of their episodes not in ``done``.

    Args:
      units: ``(method, template key, scene count)``.
      scenes: ``{template key: [scene index, ...]}``.
      done: ``(scene, method)`` episodes already run.
    """
    return [(m, t, sum((s, m) not in done for s in scenes[t])) for m, t, _ in units]


def worker_command(command: Sequence[str], part: int, parts: int, out: pathlib.Path,
                   head: int = 0) -> list[str]:  # fmt: skip
    """The command line of part ``part`` of ``parts``: ``command`` plus its part flags.

    ``--part I/P/N``: the parts share the units by what is left of them after the first
    ``N`` episodes of the run's file (``head``: those it held when the workers were started),
    the same for every worker whenever it reads the file, which the others append to. Later
    flags win in argparse: the worker's ``--workers``, ``--part`` and ``--resume`` override
    whatever ``command`` says.
    """
    return [*command, "--workers", "1", "--part", f"{part}/{parts}/{head}", "--resume", str(out)]


def run_workers(command: Sequence[str], workers: int, out: pathlib.Path,
                wanted: AbstractSet[tuple[int, str]]) -> None:  # fmt: skip
    """Run ``workers`` copies of ``command``, each on its share of the units, and wait.

    Args:
      command: the study's command line, e.g. ``[python, -m, experiments.sim_eval, *argv]``.
      workers: P, the number of processes.
      out: the run's folder (the workers resume it; their logs go to ``worker<I>.log``).
      wanted: the run's ``(scene, method)`` episodes, for the progress bar (the folder may
        also hold episodes of methods or scenes this run does not ask for).

    Raises:
      SystemExit: a worker failed (the finished episodes are kept).
    """
    from tqdm import tqdm

    env = dict(os.environ)
    # Processes sharing one accelerator must not each preallocate most of its memory.
    env.setdefault("XLA_PYTHON_CLIENT_MEM_FRACTION", f"{min(0.75, 0.9 / workers):.3f}")
    store = EpisodeStore(out / EPISODES)
    initial = len(store.done & wanted)
    procs = []
    for i in range(workers):
        log = open(out / f"worker{i}.log", "w")
        cmd = worker_command(command, i, workers, out, head=len(store.rows))
        procs.append((subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env), log))
    try:
        with tqdm(total=len(wanted), initial=initial, desc=f"episodes ({workers} workers)",
                  unit="ep") as bar:  # fmt: skip
            while True:
                running = any(pr.poll() is None for pr, _ in procs)
                bar.update(max(0, len(store.refresh().done & wanted) - bar.n))
                if not running:  # counted after the last worker ended: its last episodes too
                    break
                time.sleep(2.0)
    finally:
        for pr, log in procs:
            if pr.poll() is None:  # this process is being stopped: stop the workers too
                pr.kill()
                pr.wait()
            log.close()
    failed = [i for i, (pr, _) in enumerate(procs) if pr.returncode]
    if failed:
        raise SystemExit(f"sim_eval: workers {failed} failed; see {out}/worker*.log "
                         f"(finished episodes are kept; rerun with --resume {out})")  # fmt: skip


class ParentWatch:
    """Tells a worker whether the process that started it is gone (a killed study).

    A worker whose parent died stops at its next check instead of running on unseen; the
    store already keeps a resumed run from writing any episode twice.
    """

    def __init__(self):
        self.parent = os.getppid()

    def check(self) -> None:
        """Exit if the parent process is gone (this process was re-parented)."""
        if os.getppid() != self.parent:
            print("sim_eval: the parent process is gone; this worker stops", file=sys.stderr)
            raise SystemExit(3)
