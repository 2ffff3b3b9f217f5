"""Which code made a study's episodes: recorded in ``config.json``, checked on ``--resume``.

A study is split over many runs (``--resume``), often over several sessions, and every
episode of one folder must be made by the same code: a resumed run on changed code would
mix two planners in one file, and nothing in the rows would show it. :func:`code_version`
fingerprints the code that makes episodes (the SHA-256 of every ``.py`` file of the
installed ``rmpc_jax`` package and of every file of ``assets/``, and the versions of MuJoCo,
JAX, jaxlib and :data:`LIBRARIES`), with the git commit and whether the working tree had uncommitted changes, for the reader.
:func:`check_code` refuses to resume a run whose recorded fingerprint differs from this
code's, unless the caller allows it (``sim_eval --allow-code-change``, for a change that
keeps the episodes as they were, e.g. a new report); an allowed change is kept in
``code_history`` with the number of episodes made before it.

Only the fingerprint and the library versions decide; the commit may differ (a commit that
changes only docs or tests leaves the package, and so the fingerprint, as it was).

The machine is recorded too, not checked: :func:`host` names the CPU and the numerical
libraries, and every run of a folder (the first and each ``--resume``) appends its host to
``config.json``'s ``hosts`` with the number of episodes already there (``from_episode``).
The same code and versions on another CPU can give other floats (XLA compiles for the
host's instruction set): on two 2-core AMD machines the car's perturbed RMPC episode of one
scene parted at its 35th step (docs/results/rccar500_perturbed_h24/README.md), so a folder
whose episodes came from several hosts is the same study, but not the same bits.
"""

from __future__ import annotations

import hashlib
import json
import os
import pathlib
import platform
import subprocess
import time

# The numerical libraries whose versions make episodes (besides MuJoCo, JAX and jaxlib):
# array maths, the detector (scikit-learn), meshes (trimesh); by distribution name.
LIBRARIES = ("numpy", "scipy", "scikit-learn", "trimesh")
# The keys of code_version() that decide whether two runs' code is the same.
COMPARED = ("source_sha256", "assets_sha256", "mujoco", "jax", "jaxlib", *LIBRARIES)


# The files of assets/ that episodes read: meshes and the detector's weights (not the
# detector's evaluation report beside them).
ASSET_SUFFIXES = (".obj", ".npz")


def source_digest(root: pathlib.Path, suffixes: tuple[str, ...] = (".py",)) -> str:
    """SHA-256 over the relative path and bytes of every file under ``root`` ending in ``suffixes``."""
    h = hashlib.sha256()
    for path in sorted(p for p in pathlib.Path(root).rglob("*") if p.suffix in suffixes and p.is_file()):
        h.update(path.relative_to(root).as_posix().encode())
        h.update(b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


def git_state(folder: pathlib.Path) -> tuple[str | None, bool | None]:
    """``(commit, dirty)`` of the git checkout holding ``folder``; ``(None, None)`` outside one.

    ``dirty``: tracked files differ from the commit (untracked files are not counted).
    """
    def git(*args):
        return subprocess.run(["git", "-C", str(folder), *args], capture_output=True, text=True,
                              timeout=30, check=True).stdout.strip()  # fmt: skip

    try:
        commit = git("rev-parse", "HEAD")
        dirty = bool(git("status", "--porcelain", "--untracked-files=no"))
    except (OSError, subprocess.SubprocessError):
        return None, None
    return commit, dirty


def code_version(root: pathlib.Path | None = None, assets: pathlib.Path | None = None) -> dict:
    """The fingerprint of the code that makes episodes, as recorded in ``config.json``.

    Args:
      root: the package folder (default: the installed ``rmpc_jax``).
      assets: the data it reads (default :data:`rmpc_jax.library.ASSETS_DIR`): its files
        ending in :data:`ASSET_SUFFIXES`, the meshes and the detector's weights (which
        ``experiments.train_detector`` rewrites).

    Returns:
      ``{"source_sha256", "assets_sha256", "mujoco", "jax", "jaxlib", <LIBRARIES>, "commit",
      "dirty"}``; ``commit`` and ``dirty`` are None outside a git checkout.
    """
    from importlib import metadata

    import jax
    import jaxlib
    import mujoco

    import rmpc_jax
    from rmpc_jax.library import ASSETS_DIR

    root = pathlib.Path(rmpc_jax.__file__).parent if root is None else pathlib.Path(root)
    assets = ASSETS_DIR if assets is None else pathlib.Path(assets)
    commit, dirty = git_state(root)
    return {"source_sha256": source_digest(root), "assets_sha256": source_digest(assets, ASSET_SUFFIXES),
            "mujoco": mujoco.__version__, "jax": jax.__version__, "jaxlib": jaxlib.__version__,
            **{lib: metadata.version(lib) for lib in LIBRARIES}, "commit": commit,
            "dirty": dirty}  # fmt: skip


def fingerprint(code: dict) -> str:
    """A short digest of the :data:`COMPARED` values of a :func:`code_version` (16 hex digits).

    Rows carry it (``code``), and a Ray task compares its own with the driver's.
    """
    text = json.dumps({k: code.get(k) for k in COMPARED}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# The CPU flags recorded by host(): the vector extensions XLA and MuJoCo compile for.
ISA_FLAGS = ("sse4_2", "avx", "avx2", "fma", "avx512f", "avx512_bf16", "amx_tile", "asimd", "sve")


def host(cpuinfo: str | None = None) -> dict:
    """The machine running this process, for the reader of ``config.json`` (not compared).

    With ``--cluster ray`` it is the driver's; the tasks may run on other machines.

    Args:
      cpuinfo: the text of ``/proc/cpuinfo`` (default: read it; empty where there is none).

    Returns:
      ``{"cpu", "cpu_family_model", "isa", "cores", "machine", "numpy", "scipy"}``: the CPU's
      model name and ``family/model`` (x86), the :data:`ISA_FLAGS` it has, the cores this
      process may use, the architecture and two numerical libraries' versions.
    """
    import numpy
    import scipy

    if cpuinfo is None:
        try:
            cpuinfo = pathlib.Path("/proc/cpuinfo").read_text()
        except OSError:
            cpuinfo = ""
    fields: dict[str, str] = {}
    for line in cpuinfo.splitlines():
        key, sep, value = line.partition(":")
        if sep:
            fields.setdefault(key.strip(), value.strip())
    flags = set((fields.get("flags") or fields.get("Features") or "").split())
    family, model = fields.get("cpu family"), fields.get("model")
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count()
    return {"cpu": fields.get("model name") or platform.processor() or None,
            "cpu_family_model": f"{family}/{model}" if family and model else None,
            "isa": [f for f in ISA_FLAGS if f in flags], "cores": cores,
            "machine": platform.machine(), "numpy": numpy.__version__,
            "scipy": scipy.__version__}  # fmt: skip


def hosts_after(saved: dict | None, done: int) -> list[dict]:
    """``hosts`` to record for a run that starts with ``done`` episodes: the saved ones + this one.

    Args:
      saved: the run's ``config.json`` (None for a new run).
      done: episodes its file holds now.
    """
    earlier = list((saved or {}).get("hosts") or [])
    now = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    return earlier + [{**host(), "from_episode": int(done), "started": now}]


def describe(code: dict | None) -> str:
    """One line naming a recorded code version."""
    if not code:
        return "no recorded code version"
    where = "no git checkout" if code.get("commit") is None else (
        f"commit {code['commit'][:10]}" + (" with uncommitted changes" if code.get("dirty") else "")
    )  # fmt: skip
    return (f"source {str(code.get('source_sha256'))[:12]}, {where}, MuJoCo {code.get('mujoco')}, "
            f"JAX {code.get('jax')}")  # fmt: skip


def check_code(saved: dict, code: dict, folder: pathlib.Path, done: int,
               allow: bool = False) -> tuple[list[dict], str | None]:  # fmt: skip
    """Whether a run recorded in ``saved`` may be resumed by ``code``, and its history after.

    Args:
      saved: the run's ``config.json``.
      code: this code's :func:`code_version`.
      folder: the run's folder (named in the messages).
      done: episodes the run's file holds now (recorded with an allowed change).
      allow: resume even though the code differs (``--allow-code-change``).

    Returns:
      ``(code_history, warning)``: the ``code_history`` to record (the saved one, plus the
      saved code with ``"until_episode": done`` where it differs from ``code``), and a
      message for the user where the run records no code version or the change was allowed
      (None otherwise).

    Raises:
      ValueError: the code differs and ``allow`` is False; the message names
        ``--allow-code-change`` and both versions.
    """
    history = list(saved.get("code_history") or [])
    old = saved.get("code")
    if old is not None and all(old.get(k) == code.get(k) for k in COMPARED):
        return history, None
    entry = {**(old or {"source_sha256": None}), "until_episode": int(done)}
    config = pathlib.Path(folder) / "config.json"
    if old is None:
        return history + [entry], (
            f"{config} records no code version (written before sim_eval recorded one), so "
            "this run cannot check that its episodes are made by the same code as the "
            f"{done} already there; recorded in code_history"
        )  # fmt: skip
    which = [k for k in COMPARED if old.get(k) != code.get(k)]
    message = (f"{config} was written by other code ({describe(old)}) than this "
               f"({describe(code)}; differs in {', '.join(which)})")  # fmt: skip
    if not allow:
        raise ValueError(
            f"--resume: {message}, and its {done} episodes would mix with this code's: "
            "write to a new --out, or pass --allow-code-change if the change keeps the "
            "episodes as they were (it is recorded in code_history)"
        )  # fmt: skip
    return history + [entry], f"{message}; resumed with --allow-code-change, recorded in code_history"
