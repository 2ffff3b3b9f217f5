"""A study as Ray tasks (rmpc_jax.study.cluster) on a local Ray instance of 2 CPUs.

One unit (``direct`` on 4 scenes of one template, in the perturbed world without
perception) and 2 task slots: the unit is split into
2 chunks of 2 scenes, each run by a Ray worker process of its own. Every Ray run is
compared with a ``--workers 1`` run of the same flags at tolerance 0. Ray binds to the
loopback address only, and its workers share a JAX compilation cache, so that a worker
started for a retry loads the unit instead of compiling it. Faults are injected through
the tasks' ``runtime_env`` (cluster.FAULTS_ENV), which only these tests pass to
``run_chunks``. tests/test_cluster_chaos.py runs a cluster of three nodes.
"""

import functools
import json
import os
import pathlib
import re
import shutil
import socket
import subprocess
import sys
import time

import pytest

from experiments import sim_eval
from rmpc_jax.study import cluster, provenance, store
from rmpc_jax.study.cluster import Chunk, gpu_share, make_chunks, task_options, task_slots
from rmpc_jax.study.config import ConfigError, EvalConfig
from rmpc_jax.study.evaluate import run_study
from rmpc_jax.study.scenes import load_scenes

# Ray starts its processes through subprocess (fork, then exec at once), which JAX warns of.
pytestmark = pytest.mark.filterwarnings("ignore:os.fork\\(\\) was called:RuntimeWarning")
ROOT = pathlib.Path(__file__).resolve().parents[1]
# The perturbed world without perception (C MuJoCo, noisy true poses): what is tested is the
# scheduling, whatever the world; the ideal world's MJX episode would cost each Ray worker
# ~30 s of compilation.
FLAGS = {"scenes": 4, "single_template": True, "num_objects": 2, "steps": 6, "methods": ("direct",),
         "world": "perturbed", "perception": False}  # fmt: skip
ARGS = ["--scenes", "4", "--single-template", "--num-objects", "2", "--steps", "6",
        "--methods", "direct", "--world", "perturbed", "--no-perception"]  # fmt: skip


@pytest.fixture(scope="module")
def ray_address(tmp_path_factory):
    """A local Ray instance with 2 CPUs on 127.0.0.1, for the module; its address."""
    with pytest.MonkeyPatch.context() as mp:
        # Ray binds to the machine's network address unless clusters are off (its switch
        # for Windows and macOS hosts); off, every Ray process listens on 127.0.0.1 only.
        mp.setenv("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
        mp.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path_factory.mktemp("jax_cache")))
        import ray

        mp.setattr(ray._private.ray_constants, "ENABLE_RAY_CLUSTER", False)  # ray imported earlier
        ctx = ray.init(address="local", num_cpus=2, include_dashboard=False)  # a new instance
        try:
            assert ray.nodes()[0]["NodeManagerAddress"] == "127.0.0.1"
            yield ctx.address_info["address"]
        finally:
            ray.shutdown()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The study run by this process alone (--workers 1)."""
    out = tmp_path_factory.mktemp("local")
    run_study(EvalConfig.from_flags(**FLAGS, out=out), progress=False)
    return out


@pytest.fixture(scope="module")
def ray_run(tmp_path_factory, ray_address):
    out = tmp_path_factory.mktemp("ray")
    run_study(EvalConfig.from_flags(**FLAGS, cluster="ray", out=out), progress=False)
    return out


def _lines(folder):
    return (folder / store.EPISODES).read_text().splitlines()


# Row fields that say when and where an episode ran, not what it was.
NOT_COMPARED = ("wall_s", "host", "code")


def _episodes(folder, method="direct"):
    """``{(scene, method): row less NOT_COMPARED}`` of ``method``, checking no pair appears twice."""
    rows = [json.loads(x) for x in _lines(folder)] if (folder / store.EPISODES).exists() else []
    keys = [store.episode_key(r) for r in rows]
    assert len(set(keys)) == len(keys), "a (scene, method) pair appears twice"
    return {store.episode_key(r): {k: v for k, v in r.items() if k not in NOT_COMPARED}
            for r in rows if r["method"] == method}  # fmt: skip


def _chunk(scenes):
    """The driver's name for the chunk of ``scenes`` of FLAGS' unit (Chunk.name)."""
    return Chunk("direct", load_scenes(EvalConfig.from_flags(**FLAGS))[0]["obj"].template_key(), scenes).name()


def _driver(monkeypatch, faults=None, **kwargs):
    """Make run_study's Ray driver run_chunks(**kwargs), its tasks with ``faults``."""
    if faults is not None:
        kwargs["runtime_env"] = {"env_vars": {cluster.FAULTS_ENV: json.dumps(faults)}}
    monkeypatch.setattr(cluster, "run_chunks", functools.partial(cluster.run_chunks, **kwargs))


def test_chunks_split_units_along_their_batches():
    units = [("rmpc", "a", list(range(10)), 1), ("rmp", "a", list(range(10)), 1)]
    assert make_chunks(units, 2) == [Chunk("rmpc", "a", tuple(range(10))),
                                     Chunk("rmp", "a", tuple(range(10)))]  # fmt: skip
    chunks = make_chunks(units, 8)  # 4 chunks a unit, in the unit's order
    assert [c.scenes for c in chunks[:4]] == [(0, 1, 2), (3, 4, 5), (6, 7, 8), (9,)]
    assert [c.method for c in chunks] == ["rmpc"] * 4 + ["rmp"] * 4
    # Batches of 4: chunks are whole batches, and a unit is never cut finer than them.
    batched = make_chunks([("mpc", "b", list(range(10)), 4), ("rmp", "b", [3, 7], 1)], 8)
    assert [c.scenes for c in batched if c.method == "mpc"] == [tuple(range(4)), (4, 5, 6, 7), (8, 9)]
    assert [c.scenes for c in batched if c.method == "rmp"] == [(3, 7)]  # 2 of 12 scenes: 1 of 8
    # Units get chunks in proportion to their scenes; every scene is in one chunk.
    big = make_chunks([("rmpc", "a", list(range(300)), 1), ("rmpc", "b", list(range(30)), 1)], 11)
    assert sum(c.template == "a" for c in big) == 10 and sum(c.template == "b" for c in big) == 1
    assert sorted(s for c in big if c.template == "a" for s in c.scenes) == list(range(300))


def test_tasks_ask_for_their_gpu_share():
    assert gpu_share(None, 0) == 0.0 and gpu_share(None, 8) == cluster.DEFAULT_GPU_SHARE
    assert gpu_share(0.5, 1) == 0.5 and gpu_share(0, 4) == 0.0
    with pytest.raises(ConfigError, match="--gpus-per-task: 2 asked; .* at most 1 GPUs"):
        gpu_share(2, 1)
    assert task_slots({"CPU": 2.0}, 0.0) == 2
    assert task_slots({"CPU": 32.0, "GPU": 2.0}, 0.25) == 8  # 4 tasks a GPU
    assert task_slots({"CPU": 4.0, "GPU": 2.0}, 0.25) == 4  # one CPU a task
    # The share's memory, whatever the driver's; test hooks and other variables stay home.
    driver = {"XLA_FLAGS": "--xla_gpu_deterministic_ops=true", "HOME": "/x",
              "XLA_PYTHON_CLIENT_MEM_FRACTION": "0.9", cluster.FAULTS_ENV: '{"exit_on": [0]}'}  # fmt: skip
    gpu = task_options(0.25, env=driver)
    assert (gpu["num_gpus"], gpu["num_cpus"], gpu["max_calls"]) == (0.25, 1, 1)
    assert gpu["max_retries"] == 0 and gpu["retry_exceptions"] is False  # the driver retries
    assert gpu["runtime_env"]["env_vars"] == {"XLA_FLAGS": "--xla_gpu_deterministic_ops=true",
                                              "XLA_PYTHON_CLIENT_MEM_FRACTION": "0.225",
                                              "OMP_NUM_THREADS": "1"}  # fmt: skip
    whole = task_options(1.0, env=driver)["runtime_env"]["env_vars"]  # a GPU of its own
    assert whole["XLA_PYTHON_CLIENT_MEM_FRACTION"] == "0.9"
    cpu = task_options(0.0, env={})  # a worker process keeps its compiled planners
    assert (cpu["num_gpus"], cpu["max_calls"]) == (0.0, 0)
    assert cpu["runtime_env"]["env_vars"] == {"JAX_PLATFORMS": "cpu",  # no GPU memory taken
                                              "OMP_NUM_THREADS": "1"}  # fmt: skip


def test_cluster_flags_are_checked_and_only_schedule():
    for flags, says in (({"cluster": "slurm"}, "--cluster: unknown 'slurm'"),
                        ({"address": "auto"}, "only with --cluster ray"),
                        ({"cluster": "ray", "workers": 2}, "--workers: local processes"),
                        ({"cluster": "ray", "gpus_per_task": -1.0}, "--gpus-per-task: must be >= 0"),
                        ({"ship_code": True}, "--ship-code: only with --cluster ray"),
                        ({"fail_fast": True}, "--fail-fast: only with --cluster ray"),
                        ({"task_timeout": 60.0}, "--task-timeout: only with --cluster ray"),
                        ({"cluster": "ray", "task_timeout": 0}, "--task-timeout: a finite number of seconds > 0, got 0"),
                        ({"cluster": "ray", "task_timeout": float("inf")}, "--task-timeout: .*, got inf"),
                        ({"cluster": "ray", "task_timeout": float("nan")}, "--task-timeout: .*, got nan"),
                        ({"cluster": "ray", "task_timeout": "1h"}, "--task-timeout: .*, got '1h'")):  # fmt: skip
        with pytest.raises(ConfigError, match=says):
            EvalConfig.from_flags(**flags)
    assert EvalConfig.from_flags(cluster="ray", task_timeout=2).run.task_timeout == 2
    for key in ("cluster", "address", "gpus_per_task", "ship_code", "task_timeout", "fail_fast"):
        assert key not in store.RESUME_KEYS and key not in store.RESTORED_KEYS
        assert key in cluster.SCHEDULING
    local = EvalConfig.from_flags(backend="c").to_json()
    ray = EvalConfig.from_flags(backend="c", cluster="ray", address="auto", ship_code=True, task_timeout=60.0,
                     fail_fast=True)  # fmt: skip
    store.check_resume(local, ray.to_json(), ".")
    assert cluster.study_key(ray, {}) == cluster.study_key(EvalConfig.from_flags(backend="c"), {})
    cfg, _ = sim_eval.parse_args(ARGS + ["--cluster", "ray", "--ship-code", "--task-timeout", "30",
                                         "--fail-fast"])  # fmt: skip
    assert (cfg.run.ship_code, cfg.run.task_timeout, cfg.run.fail_fast) == (True, 30.0, True)
    cfg, _ = sim_eval.parse_args(ARGS + ["--cluster", "ray"])
    assert (cfg.run.ship_code, cfg.run.task_timeout, cfg.run.fail_fast) == (False, 4 * 3600.0, False)


def test_without_ray_the_cluster_flag_names_the_extra(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    with pytest.raises(ConfigError, match=re.escape('pip install -e ".[cluster]"')):
        run_study(EvalConfig.from_flags(**FLAGS, cluster="ray", out=tmp_path), progress=False)
    assert not any(tmp_path.iterdir())


def test_code_is_shipped_only_where_this_process_joins_ray(ray_address, tmp_path):
    """The fixture joined Ray without a runtime_env: there is no job to ship the code with."""
    with pytest.raises(ConfigError, match="--ship-code: this process joined Ray already"):
        run_study(EvalConfig.from_flags(**FLAGS, cluster="ray", ship_code=True, out=tmp_path), progress=False)
    assert not any(tmp_path.iterdir())  # refused before anything is written


def test_ray_gives_the_episodes_of_one_process(reference, ray_run):
    assert len(_lines(ray_run)) == 4
    assert _episodes(ray_run) == _episodes(reference)  # every field but wall_s, exactly
    saved = json.loads((ray_run / "config.json").read_text())
    assert (saved["cluster"], saved["gpus_per_task"], saved["backend"]) == ("ray", 0.0, "c")
    assert saved["backend"] == json.loads((reference / "config.json").read_text())["backend"]
    # The driver writes the summary and figures; only the episodes' wall time differs.
    ray_sum, ref_sum = (json.loads((d / "summary.json").read_text())["direct"] for d in (ray_run, reference))
    ray_sum.pop("wall_s_mean"), ref_sum.pop("wall_s_mean")
    assert ray_sum == ref_sum
    assert (ray_run / "success_by_steps.json").read_text() == (reference / "success_by_steps.json").read_text()
    for name in ("recall_collision.png", "trajectories.png", "success_by_steps.png"):
        assert (ray_run / name).stat().st_size > 1000


def test_resume_after_an_interrupted_ray_run(reference, ray_run, tmp_path, capsys):
    """Two episodes finished, a third cut mid-write, and a row of another method's run."""
    full = _lines(ray_run)
    for name in ("scenes.json", "config.json"):
        shutil.copy(ray_run / name, tmp_path / name)
    other = {**json.loads(full[0]), "method": "rmp"}
    (tmp_path / store.EPISODES).write_text(
        "\n".join([full[0], json.dumps(other), full[1]]) + "\n" + full[2][:30])
    run_study(EvalConfig.from_flags(**FLAGS, cluster="ray", resume=tmp_path), progress=True)
    lines = _lines(tmp_path)
    assert lines[:3] == [full[0], json.dumps(other), full[1]] and len(lines) == 5
    assert _episodes(tmp_path) == _episodes(reference)
    err = capsys.readouterr().err
    assert "2 chunks of 1 units" in err  # the two scenes left, one chunk each
    bars = re.findall(r"episodes \(Ray, 2 chunks\):\s+\d+%\|[^|]*\| (\d+)/(\d+)", err)
    assert bars[0] == ("2", "4") and bars[-1] == ("4", "4"), bars  # this run's pairs only


def test_without_streaming_each_chunk_comes_whole(reference, ray_address, tmp_path, monkeypatch):
    """Ray Client (ray://) cannot stream generator tasks: a chunk's rows then come as one list."""
    monkeypatch.setattr(cluster, "_client_mode", lambda ray: True)
    run_study(EvalConfig.from_flags(**FLAGS, cluster="ray", out=tmp_path), progress=False)
    assert _episodes(tmp_path) == _episodes(reference)


def test_a_killed_worker_is_retried_and_no_row_is_lost_or_doubled(reference, ray_address,
                                                                   tmp_path, monkeypatch, capsys):  # fmt: skip
    """The first chunk to yield a row kills its worker process; the driver runs the chunk's rest."""
    marker = tmp_path / "killed"
    _driver(monkeypatch, {"kill_after": [1, str(marker)]})
    out = tmp_path / "run"
    run_study(EvalConfig.from_flags(**FLAGS, cluster="ray", out=out), progress=False)
    assert marker.exists()  # a worker died with one of its chunk's two rows sent
    # The second attempt ran the dead chunk's one scene left: no row came twice.
    assert re.search(r"scenes \[\d, \d\]: WorkerCrashedError: .*running its 1 scenes left "
                     r"again \(attempt 2 of 4\)", capsys.readouterr().err)  # fmt: skip
    assert len(_lines(out)) == 4
    assert _episodes(out) == _episodes(reference)


def test_a_task_of_other_code_fails_its_chunk(ray_address, tmp_path, monkeypatch):
    """The driver's code fingerprint differs from the workers': no chunk yields a row."""
    real = provenance.code_version()
    other = {**real, "source_sha256": "0" * 64}
    monkeypatch.setattr(provenance, "code_version", lambda *a, **k: dict(other))
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as e:
        run_study(EvalConfig.from_flags(**FLAGS, cluster="ray", out=out), progress=False)
    message = str(e.value)
    assert "2 of 2 Ray chunks failed" in message, message
    for scenes in ((0, 1), (2, 3)):
        assert f"{_chunk(scenes)}: CodeMismatch: the Ray worker {socket.gethostname()}" in message
    assert f"runs code {provenance.fingerprint(real)}, the driver code {provenance.fingerprint(other)}" in message
    assert _episodes(out) == {}  # nothing appended


def test_failed_chunks_are_listed_and_a_hung_one_times_out(reference, ray_address, tmp_path,
                                                           monkeypatch):  # fmt: skip
    """Scenes 0 and 1 raise; scenes 2 and 3 hang (no go file) until their timeout cancels them."""
    faults = {"raise_on": [["direct", 0]], "wait_after": [0, str(tmp_path), None]}
    _driver(monkeypatch, faults)
    with pytest.raises(SystemExit) as e:
        run_study(EvalConfig.from_flags(**FLAGS, cluster="ray", task_timeout=3, out=tmp_path / "run"),
                  progress=False)  # fmt: skip
    assert str(e.value).splitlines()[1:3] == [
        f"  {_chunk((0, 1))}: RuntimeError: fault injected ({cluster.FAULTS_ENV}): raise_on "
        "[['direct', 0]]",
        f"  {_chunk((2, 3))}: timed out: no row for 3 s; cancelled"]  # fmt: skip
    assert len(list(tmp_path.glob("[0-9]*"))) == 1  # the hung task reached its wait
    # Fail fast: the first failure cancels the other chunk, which would hang.
    t0 = time.monotonic()
    with pytest.raises(SystemExit, match=r"1 of 2 Ray chunks failed; stopped at the first "
                       r"\(fail-fast\), 1 chunks cancelled:\n  direct / pusher/.*, "
                       r"scenes \[0, 1\]: RuntimeError"):  # fmt: skip
        run_study(EvalConfig.from_flags(**FLAGS, cluster="ray", fail_fast=True, out=tmp_path / "fast"),
                  progress=False)  # fmt: skip
    assert time.monotonic() - t0 < 60
    assert _episodes(tmp_path / "run") == _episodes(tmp_path / "fast") == {}


def test_ray_runs_refuse_a_folder_of_other_flags(ray_run, ray_address, tmp_path):
    folder = tmp_path / "run"
    shutil.copytree(ray_run, folder)
    before = (folder / store.EPISODES).read_text()
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    res = subprocess.run([sys.executable, "-m", "experiments.sim_eval", *ARGS, "--steps", "7",
                          "--cluster", "ray", "--address", ray_address, "--resume", str(folder)],
                         cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert res.returncode == 2 and "--steps was 6, now 7" in res.stderr, res.stderr[-2000:]
    res = subprocess.run([sys.executable, "-m", "experiments.sim_eval", *ARGS, "--cluster", "ray",
                          "--address", ray_address, "--out", str(folder)],
                         cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert res.returncode == 2 and f"--resume {folder}" in res.stderr, res.stderr[-2000:]
    with pytest.raises(ValueError, match="--steps was 6, now 7"):
        run_study(EvalConfig.from_flags(**{**FLAGS, "steps": 7}, cluster="ray", resume=folder), progress=False)
    assert (folder / store.EPISODES).read_text() == before
    # The cluster flags only schedule: the finished Ray run resumes locally, adding nothing.
    run_study(EvalConfig.from_flags(**FLAGS, resume=folder), progress=False)
    assert (folder / store.EPISODES).read_text() == before
