"""The resumable episode store of a study folder: ``episodes.jsonl`` and ``config.json``.

A study folder holds one run. ``episodes.jsonl`` has one JSON line per (scene, method),
appended and forced to disk as soon as the episode ends, so that a killed run loses at most
the episode in flight. Several processes (``--workers``) append to one file under an
exclusive lock beside it; :meth:`EpisodeStore.append` re-reads what the others wrote under
that lock and refuses a (scene, method) pair that is already there, so that the file holds
every pair at most once whatever the processes do. A torn last line (a process killed while
writing) is cut from the file before anything is appended after it.

``config.json`` records the run's flags. A folder that holds a run is continued only by
resuming it, with the flags that change what an episode does (:data:`RESUME_KEYS`) repeated
unchanged; :func:`check_new_folder` and :func:`check_resume` enforce that.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import pathlib
from collections.abc import Iterable, Iterator

EPISODES = "episodes.jsonl"
CONFIG = "config.json"

# Flags that change what an episode does; a resumed run must repeat them (the others, e.g.
# --scenes, --methods, --workers or --batch, only choose or schedule the (scene, method) pairs).
RESUME_KEYS = ("scenes_file", "seed", "num_objects", "robot", "samples", "horizon", "steps",
               "world", "perception", "prune_pairs", "single_template", "pose_approach",
               "shaping", "backend", "search", "iterations", "elites", "true_yaw",
               "pose_noise", "variants", "variation", "quantile", "table_friction",
               "disturbance", "escape_after", "lookahead_substeps")  # fmt: skip
# What a config.json written before a key existed ran with (the key's meaning then).
LEGACY_FLAGS = {"search": "sample", "iterations": 1, "elites": None, "true_yaw": False,
                "pose_noise": True, "variants": 1, "variation": 0.3, "quantile": None,
                "table_friction": "axes", "disturbance": 1.0, "escape_after": 0,
                "lookahead_substeps": None}  # fmt: skip
# The perturbed world of a config.json without "world_version" (floor friction 1 for every
# object; rmpc_jax.loop.host.WORLD_VERSION). It is checked on resume, never restored.
LEGACY_WORLD_VERSION = 1
# The --steps auto rule of a config.json without "budget_rule" (rmpc_jax.study.budget).
LEGACY_BUDGET_RULE = "max(80, ceil(4 * L / (v_max * 0.1 s)))"
# Values that a run records and a resumed run must share, checked but never restored:
# (the flag and value that make the value count, its key, what a config.json written
# before the key existed ran, what the value is, where this code's comes from).
RECORDED = (
    ("world", "perturbed", "world_version", LEGACY_WORLD_VERSION,
     "perturbed-world version", "rmpc_jax.loop.host.WORLD_VERSION"),
    ("steps", "auto", "budget_rule", LEGACY_BUDGET_RULE,
     "--steps auto budget rule", "rmpc_jax.study.budget"),
)  # fmt: skip

# Saved flags restored as defaults when a run is resumed: RESUME_KEYS and the pair choice.
RESTORED_KEYS = RESUME_KEYS + ("scenes", "methods", "batch", "devices")


@contextlib.contextmanager
def locked(path: pathlib.Path) -> Iterator[None]:
    """Hold an exclusive lock on ``.<name>.lock`` beside ``path`` (shared by processes)."""
    with open(path.with_name("." + path.name + ".lock"), "w") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def episode_key(row: dict) -> tuple:
    """The ``(scene, method)`` pair a row belongs to."""
    return row["scene"], row["method"]


def complete_lines(lines: Iterable[bytes]) -> Iterator[tuple[int, dict]]:
    """``(bytes, row)`` of each complete JSON line, up to the first torn one.

    A last line without its newline, or one that is not JSON, is what a killed writer
    leaves: reading stops there. ``lines`` is a file opened in binary mode (plain or gzip).
    """
    for line in lines:
        if not line.endswith(b"\n"):
            return
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            return
        yield len(line), row


class EpisodeStore:
    """``episodes.jsonl`` of one study folder, appended by one or more processes.

    Args:
      path: the ``episodes.jsonl`` file (it need not exist yet).

    Attributes:
      rows: the rows in the file, in file order, as of the last read.
      done: their ``(scene, method)`` keys.
    """

    def __init__(self, path: pathlib.Path):
        self.path = pathlib.Path(path)
        self.rows: list[dict] = []
        self.done: set = set()
        self._offset = 0  # bytes of the file already parsed into rows
        with locked(self.path):
            self._sync()

    def _sync(self) -> None:
        """Read the lines appended since the last read; cut a torn last line (lock held).

        Only complete lines count: a last line without its newline, or one that is not
        JSON, is what a killed writer leaves, and is cut so that the next append starts on
        a clean line. A torn line can only be the last one, since every append holds the
        lock until its line is on disk.
        """
        if not self.path.exists():
            self._offset = 0
            return
        size = self.path.stat().st_size
        if size < self._offset:
            raise ValueError(f"{self.path}: shrank from {self._offset} to {size} bytes while open")
        good = self._offset
        with open(self.path, "rb") as f:
            f.seek(self._offset)
            for size_of_line, row in complete_lines(f):
                good += size_of_line
                if episode_key(row) not in self.done:
                    self.rows.append(row)
                    self.done.add(episode_key(row))
        if good != size:
            with open(self.path, "r+b") as f:
                f.truncate(good)
        self._offset = good

    def refresh(self) -> EpisodeStore:
        """Pick up rows that other processes appended; returns ``self``."""
        with locked(self.path):
            self._sync()
        return self

    def append(self, row: dict) -> bool:
        """Append ``row`` as one JSON line forced to disk, unless its pair is already there.

        Returns:
          Whether the row was written (False: another process wrote that pair first).
        """
        with locked(self.path):
            self._sync()
            if episode_key(row) in self.done:
                return False
            line = (json.dumps(row) + "\n").encode()
            with open(self.path, "ab") as f:
                f.write(line)
                f.flush()
                os.fsync(f.fileno())
            self._offset += len(line)
            self.rows.append(row)
            self.done.add(episode_key(row))
        return True


def read_done(path: pathlib.Path) -> tuple[list[dict], set]:
    """Rows already in ``episodes.jsonl`` and their (scene, method) keys (a torn last line cut)."""
    store = EpisodeStore(path)
    return store.rows, store.done


def append_row(path: pathlib.Path, row: dict) -> bool:
    """Append one row to ``episodes.jsonl`` unless its (scene, method) is there already."""
    return EpisodeStore(path).append(row)


def write_atomic(path: pathlib.Path, text: str) -> None:
    """Replace ``path`` with ``text`` in one rename, so that a kill leaves the old or the new file."""
    tmp = path.with_name("." + path.name + ".tmp")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def holds_run(folder: pathlib.Path) -> bool:
    """Whether ``folder`` holds a study run (a ``config.json`` or a non-empty ``episodes.jsonl``)."""
    folder = pathlib.Path(folder)
    episodes = folder / EPISODES
    return (folder / CONFIG).exists() or (episodes.exists() and episodes.stat().st_size > 0)


def check_new_folder(folder: pathlib.Path) -> None:
    """Refuse to start a new run in a folder that already holds one.

    Raises:
      ValueError: naming ``--resume`` and another folder.
    """
    folder = pathlib.Path(folder)
    if holds_run(folder):
        raise ValueError(
            f"--out: {folder} already holds a run ({CONFIG}, {EPISODES}); continue it with "
            f"--resume {folder}, or write this run to another folder (e.g. --out {folder}-2)"
        )


def write_config(folder: pathlib.Path, config: dict) -> None:
    """Write ``config.json`` (atomically)."""
    write_atomic(pathlib.Path(folder) / CONFIG, json.dumps(config, indent=2))


def read_config(folder: pathlib.Path) -> dict:
    """The ``config.json`` of the run in ``folder``.

    Raises:
      ValueError: the folder holds no readable ``config.json``.
    """
    path = pathlib.Path(folder) / CONFIG
    if not path.is_file():
        raise ValueError(f"--resume: {folder} holds no sim_eval run (no {CONFIG})")
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"--resume: cannot read {path}: {e}") from None


def saved_flags(saved: dict) -> dict:
    """The flags of a saved ``config.json`` that a resumed run takes as its defaults."""
    flags = {k: saved[k] for k in RESTORED_KEYS if k in saved}
    for k, v in LEGACY_FLAGS.items():
        flags.setdefault(k, v)
    if isinstance(flags.get("methods"), list):
        flags["methods"] = ",".join(flags["methods"])
    if flags.get("scenes_file") is not None:
        flags["scenes_file"] = pathlib.Path(flags["scenes_file"])
    return flags


def check_resume(saved: dict, new: dict, folder: pathlib.Path) -> None:
    """Refuse to resume with flags that would mix differently made episodes in one file.

    Args:
      saved: the run's ``config.json``.
      new: the resumed run's config, as it would be written to ``config.json``.
      folder: the run's folder (named in the message).

    Raises:
      ValueError: naming every flag of :data:`RESUME_KEYS` that differs, a perturbed
        world of another version than this code's, or ``--steps auto`` with another budget
        rule than this code's.
    """
    saved, new = {**LEGACY_FLAGS, **saved}, {**LEGACY_FLAGS, **new}
    for flag, value, key, legacy, what, source in RECORDED:
        if saved.get(flag) == value and key in new:
            was = saved.get(key, legacy)
            if was != new[key]:
                raise ValueError(
                    f"--resume: {pathlib.Path(folder) / CONFIG} records the {what} {was!r}; "
                    f"this code's is {new[key]!r} ({source}), and its episodes would mix the "
                    "two: write to a new --out"
                )  # fmt: skip
    diff = [k for k in RESUME_KEYS if k in saved and saved[k] != new[k]]
    if diff:
        raise ValueError(
            f"--resume: this run's flags differ from {pathlib.Path(folder) / CONFIG}: "
            + "; ".join(f"--{k.replace('_', '-')} was {saved[k]!r}, now {new[k]!r}" for k in diff)
            + " (repeat the original flags, or write to a new --out)"
        )
