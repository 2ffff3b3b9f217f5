"""The resumable episode store of a study folder: ``episodes.jsonl`` and ``config.json``.

A study folder holds one run, driven by one process at a time (:func:`run_lock`).
``episodes.jsonl`` has one JSON line per (scene, method), appended and forced to disk as
soon as the episode ends, so that a killed run loses at most the episode in flight.
Several processes (``--workers``) append to one file under an exclusive lock beside it;
:meth:`EpisodeStore.append` re-reads what the others wrote under that lock and refuses a
(scene, method) pair that is already there, so that the file holds every pair at most once
whatever the processes do. Reading never changes the file: a torn last line (a process
killed while writing) is cut only by the next append, and any other line that is not a row
is an error naming the file and line (:func:`scan_lines`). Why a JSON-lines file and not a
database: docs/architecture.md, "The study store".

``config.json`` records the run's flags. A folder that holds a run is continued only by
resuming it, with the flags that change what an episode does (:data:`RESUME_KEYS`) repeated
unchanged and the same scenes; :func:`check_new_folder`, :func:`check_resume` and
:func:`check_scenes` enforce that.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import pathlib
import socket
import time
from collections.abc import Iterable, Iterator, Sequence

EPISODES = "episodes.jsonl"
CONFIG = "config.json"
SCENES = "scenes.json"

# Flags that change what an episode does; a resumed run must repeat them (the others, e.g.
# --scenes, --methods, --workers or --batch, only choose or schedule the (scene, method) pairs).
RESUME_KEYS = ("scenes_file", "seed", "num_objects", "robot", "samples", "horizon", "steps",
               "world", "perception", "prune_pairs", "single_template", "pose_approach",
               "shaping", "backend", "search", "iterations", "elites", "true_yaw",
               "pose_noise", "variants", "variation", "quantile", "table_friction",
               "disturbance", "escape_after", "lookahead_substeps", "push_plan", "scene_seeds", "plan_solver",
               "tie_break", "hold", "reposition")  # fmt: skip
# What a config.json written before a key existed ran with (the key's meaning then).
LEGACY_FLAGS = {"search": "sample", "iterations": 1, "elites": None, "true_yaw": False,
                "pose_noise": True, "variants": 1, "variation": 0.3, "quantile": None,
                "table_friction": "axes", "disturbance": 1.0, "escape_after": 0,
                "lookahead_substeps": None, "push_plan": False, "scene_seeds": None,
                "plan_solver": None, "tie_break": False, "hold": None,
                "reposition": False}  # fmt: skip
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


def parse_row(line: bytes, where: str) -> dict | None:
    """The row of one complete line (None for a blank line).

    Raises:
      ValueError: the line is not a JSON object with an integer ``scene`` and a string
        ``method``; the message starts with ``where`` (file and line number).
    """
    if not line.strip():
        return None
    try:
        row = json.loads(line)
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{where}: not a JSON line ({e}); the file is damaged: "
                         "repair or remove that line, then --resume") from None  # fmt: skip
    if not isinstance(row, dict):
        raise ValueError(f"{where}: expected a JSON object (an episode row), got "
                         f"{type(row).__name__}")  # fmt: skip
    scene, method = row.get("scene"), row.get("method")
    if isinstance(scene, bool) or not isinstance(scene, int) or not isinstance(method, str):
        raise ValueError(f"{where}: an episode row needs an integer 'scene' and a string "
                         f"'method', got scene={scene!r}, method={method!r}")  # fmt: skip
    return row


def scan_lines(lines: Iterable[bytes], name: str = EPISODES,
               first_line: int = 1) -> Iterator[tuple[int, dict | None]]:  # fmt: skip
    """``(bytes, row)`` of each complete line, up to a torn last one (row None: a blank line).

    A last line without its newline is what a killed writer leaves (an append writes its
    line and the newline at once, under the lock): reading stops there. Every complete
    line must be a row (:func:`parse_row`), wherever it stands: a damaged line is an
    error naming ``name`` and its line number, never a reason to drop the lines after it.
    ``lines`` is a file opened in binary mode (plain or gzip).
    """
    for number, line in enumerate(lines, first_line):
        if not line.endswith(b"\n"):
            return
        yield len(line), parse_row(line, f"{name}:{number}")


def complete_lines(lines: Iterable[bytes], name: str = EPISODES) -> Iterator[tuple[int, dict]]:
    """``(bytes, row)`` of each row of :func:`scan_lines` (blank lines left out)."""
    for size, row in scan_lines(lines, name):
        if row is not None:
            yield size, row


TAIL = 256  # bytes before a store's offset, checked at each read: is the file still the one read


def read_tail(fd: int, offset: int) -> bytes:
    """The :data:`TAIL` bytes of an open file before ``offset``."""
    n = min(offset, TAIL)
    return os.pread(fd, n, offset - n)


class EpisodeStore:
    """``episodes.jsonl`` of one study folder, appended by one or more processes.

    Opening and :meth:`refresh` only read. :meth:`append` holds the lock beside the file,
    reads what other processes appended, cuts a torn last line (a killed writer's; the only
    change the store ever makes to what is there) and writes its row and newline in one
    write, forced to disk before it returns (an acknowledged row). A write that fails
    (``ENOSPC``) is cut again before the error propagates.

    Args:
      path: the ``episodes.jsonl`` file (it need not exist yet).

    Attributes:
      rows: the rows in the file, in file order, as of the last read (a pair's first row).
      done: their ``(scene, method)`` keys.

    Raises:
      ValueError: a damaged line (named by file and line number), or a file that was
        replaced, shrunk or rewritten under an open store (its earlier rows may be gone).
    """

    def __init__(self, path: pathlib.Path):
        self.path = pathlib.Path(path)
        self.rows: list[dict] = []
        self.done: set = set()
        self._offset = 0  # bytes of the file already parsed into rows
        self._lines = 0  # complete lines among them
        self._identity: tuple[int, int] | None = None  # (st_dev, st_ino) of the file read
        self._tail = b""  # the TAIL bytes before _offset, checked in place at each read
        self._sync()

    def _check_same_file(self, fd: int) -> None:
        """Refuse to go on reading a file that is not the one already read (stale offset)."""
        st = os.fstat(fd)
        if self._offset == 0:
            self._identity = (st.st_dev, st.st_ino)
            return
        why = None
        if (st.st_dev, st.st_ino) != self._identity:
            why = "was replaced by another file"
        elif st.st_size < self._offset:
            why = f"shrank from {self._offset} to {st.st_size} bytes"
        else:
            if read_tail(fd, self._offset) != self._tail:
                why = f"was rewritten (the end of line {self._lines} is not what was read)"
        if why:
            raise ValueError(f"{self.path} {why} while this run had it open, so the rows it "
                             "holds are no longer the ones this run read or wrote; stop, check "
                             "the file, then --resume")  # fmt: skip

    def _sync(self, cut: bool = False) -> None:
        """Read the lines appended since the last read; with ``cut``, cut a torn last line.

        ``cut`` is for the writer, lock held: the torn line is a killed writer's, and the
        next append must start on a clean line.
        """
        try:
            f = open(self.path, "rb")
        except FileNotFoundError:
            if self._offset:
                raise ValueError(f"{self.path} was removed while this run had it open; "
                                 "stop, check the folder, then --resume") from None  # fmt: skip
            return
        with f:
            self._check_same_file(f.fileno())
            f.seek(self._offset)
            for size, row in scan_lines(f, str(self.path), self._lines + 1):
                self._offset += size
                self._lines += 1
                if row is not None and episode_key(row) not in self.done:
                    self.rows.append(row)
                    self.done.add(episode_key(row))
            self._tail = read_tail(f.fileno(), self._offset)
            torn = os.fstat(f.fileno()).st_size > self._offset
        if torn and cut:
            with open(self.path, "r+b") as g:
                g.truncate(self._offset)
                os.fsync(g.fileno())

    def refresh(self) -> EpisodeStore:
        """Pick up rows that other processes appended; returns ``self``."""
        self._sync()
        return self

    def append(self, row: dict) -> bool:
        """Append ``row`` as one JSON line forced to disk, unless its pair is already there.

        Returns:
          Whether the row was written (False: another process wrote that pair first).

        Raises:
          ValueError: ``row`` is no episode row, or holds a non-finite number (not JSON).
        """
        line = (json.dumps(row, allow_nan=False) + "\n").encode()
        parse_row(line, "row")
        with locked(self.path):
            self._sync(cut=True)
            if episode_key(row) in self.done:
                return False
            fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
            try:
                if self._offset == 0:
                    self._check_same_file(fd)
                try:
                    view = memoryview(line)
                    while view:  # one write, unless the system takes part of it
                        view = view[os.write(fd, view) :]
                    os.fsync(fd)
                except BaseException:
                    os.ftruncate(fd, self._offset)  # no half line left behind (ENOSPC, a signal)
                    raise
            finally:
                os.close(fd)
            self._offset += len(line)
            self._lines += 1
            self._tail = (self._tail + line)[-TAIL:]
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


RUN_LOCK = ".run.lock"  # held by the one driver of a folder; names it to a second one


class LockError(ValueError):
    """Another driver holds a folder's run lock (:func:`run_lock`)."""


@contextlib.contextmanager
def run_lock(folder: pathlib.Path, command: Sequence[str] | None = None) -> Iterator[None]:
    """Hold the run lock of ``folder`` (created if need be) while the block runs.

    One driver per folder: a second driver, new or resuming, is refused at once, whatever
    the first is doing, and the lock goes with the process that holds it (a kill frees it).
    The lock file names its holder (process, machine, start, command) for the message, and
    is emptied when the holder lets go.

    Raises:
      LockError: another process holds the lock; the message names it.
    """
    folder = pathlib.Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    fd = os.open(folder / RUN_LOCK, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 4096, 0).decode(errors="replace").strip() or "unknown"
            raise LockError(
                f"--out/--resume: {folder} is in use by another sim_eval driver ({holder}); "
                "one driver per folder: wait for it to end, or write to another --out"
            ) from None  # fmt: skip
        me = {"pid": os.getpid(), "host": socket.gethostname(),
              "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
              "command": " ".join(command) if command else None}  # fmt: skip
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(me).encode(), 0)
        try:
            yield
        finally:
            os.ftruncate(fd, 0)  # no holder now: a later refused run leaves the file as it was
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


def new_folder(base: pathlib.Path) -> pathlib.Path:
    """Create a folder of its own for a new run: ``base``, else ``base-2``, ``base-3``, ...

    ``mkdir`` is atomic, so two runs started in the same second (the default ``--out`` is
    a timestamp) get two folders.
    """
    base = pathlib.Path(base)
    base.parent.mkdir(parents=True, exist_ok=True)
    for n in range(1, 10_000):
        path = base if n == 1 else base.with_name(f"{base.name}-{n}")
        try:
            path.mkdir()
        except FileExistsError:
            continue
        return path
    raise ValueError(f"--out: no free folder name left beside {base}")


def check_scenes(folder: pathlib.Path, items: list[dict]) -> list[dict]:
    """Refuse to resume a run on scenes other than its own; returns the saved scenes.

    Scene ``i`` of the run must be scene ``i`` of the folder's ``scenes.json`` (compared as
    JSON, not by the path of ``--scenes-file``); a run may ask for fewer or more scenes.

    Raises:
      ValueError: naming the first scene that differs.
    """
    path = pathlib.Path(folder) / SCENES
    if not path.is_file():
        return []
    try:
        saved = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"--resume: cannot read {path}: {e}") from None
    for it in items:
        i = it["scene"]
        if i < len(saved) and json.loads(json.dumps(it["obj"].to_dict())) != saved[i]:
            raise ValueError(f"--resume: scene {i} of this run is not scene {i} of {path} (was "
                             "--scenes-file changed?); repeat the run's scenes, or write to a "
                             "new --out")  # fmt: skip
    return saved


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
