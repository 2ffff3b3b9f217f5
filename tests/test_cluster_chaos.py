"""A study on a Ray cluster of three nodes under failures, as job systems test themselves.

``ray.cluster_utils.Cluster`` runs three Ray nodes on this machine, on the loopback address
only: a head that runs no tasks (``num_cpus=0``, as Ray advises for a large cluster's head),
with a Ray Client server, and two nodes of one CPU each. The study is ``rmpc`` (the
single-draw search) and ``mpc``, both of K = 4, H = 3, T = 6 and both drawing their samples
from the episode's planner key, on the first 8 held-out scenes of 2 objects (two
templates, of scenes (0, 5) and (1, 2, 3, 4, 6, 7)) in batches of 2, in the perturbed world
without perception (C MuJoCo worlds and look-aheads: a Ray worker compiles nothing but the
planners). One run folder goes through every fault in turn:

1. its driver is SIGKILLed while mpc's chunk of (1, 2, 3, 4, 6, 7) waits with a row sent,
   the other three chunks done; a copy of the folder is resumed locally;
2. it is resumed through a real Ray Client server (``ray://``), the code shipped to the
   workers: the scenes left make two chunks, one raises, the other has every attempt's
   worker die (its retries run out), and the driver's message names both;
3. it is resumed on Ray while the node under a chunk that has sent a row is removed; the
   chunk's scenes left run again on the other node.

Each run ends with exactly its (scene, method) pairs, each row equal at tolerance 0 (but for
when and where it ran) to the rows of one process (``--workers 1``), although the resumed
and retried chunks batch their scenes left otherwise than the unit did.

Faults are injected through the tasks' ``runtime_env`` (cluster.FAULTS_ENV), which only
these tests pass to ``run_chunks``. A task that waits (``wait_after``) notes its Ray node
and chunk in the wait folder, so that a test knows which node to take down.
"""

import functools
import json
import os
import pathlib
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest

from rmpc_jax.study import cluster, store
from rmpc_jax.study.config import EvalConfig
from rmpc_jax.study.evaluate import run_study

# Ray starts its processes through subprocess (fork, then exec at once), which JAX warns of.
pytestmark = pytest.mark.filterwarnings("ignore:os.fork\\(\\) was called:RuntimeWarning")
ROOT = pathlib.Path(__file__).resolve().parents[1]
FLAGS = {"scenes": 8, "num_objects": 2, "steps": 6, "methods": ("rmpc", "mpc"), "search": "sample",
         "samples": 4, "horizon": 3, "world": "perturbed", "perception": False, "batch": 2}  # fmt: skip
ARGS = ["--scenes", "8", "--num-objects", "2", "--steps", "6", "--methods", "rmpc,mpc",
        "--search", "sample", "--samples", "4", "--horizon", "3", "--world", "perturbed",
        "--no-perception", "--batch", "2"]  # fmt: skip
WANTED = {(s, m) for s in range(8) for m in ("rmpc", "mpc")}
NOT_COMPARED = ("wall_s", "host", "code")  # when and where an episode ran, not what it was
BIG = "mpc / pusher/box/box, scenes "  # cluster.Chunk.name of mpc's chunks of the 6-scene template


@pytest.fixture(scope="module")
def ray_cluster():
    """The head (no CPUs, a Ray Client server) and two nodes of one CPU: (cluster, client port)."""
    with pytest.MonkeyPatch.context() as mp:
        # As tests/test_cluster.py: with clusters off, every Ray process listens on 127.0.0.1.
        mp.setenv("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
        import ray
        from ray.cluster_utils import Cluster

        mp.setattr(ray._private.ray_constants, "ENABLE_RAY_CLUSTER", False)
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        nodes = Cluster(initialize_head=True, enable_token_auth=False,
                        head_node_args={"num_cpus": 0, "node_ip_address": "127.0.0.1",
                                        "include_dashboard": False, "ray_client_server_port": port})  # fmt: skip
        try:
            for _ in range(2):
                nodes.add_node(num_cpus=1, node_ip_address="127.0.0.1")
            yield nodes, port
        finally:
            ray.shutdown()
            nodes.shutdown()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The study's rows as this process alone (--workers 1) makes them."""
    out = tmp_path_factory.mktemp("local")
    run_study(EvalConfig.from_flags(**FLAGS, out=out), progress=False)
    assert set(_episodes(out)) == WANTED
    return _episodes(out)


@pytest.fixture(scope="module")
def killed(ray_cluster, tmp_path_factory):
    """The run whose driver (a process of its own) was SIGKILLed: its folder and the driver's log."""
    nodes, _ = ray_cluster
    tmp = tmp_path_factory.mktemp("killed")
    hold, out, log = tmp / "hold", tmp / "run", tmp / "driver.log"
    hold.mkdir()
    faults = json.dumps(_faults(wait_after=[1, str(hold), ["mpc", 1]]))
    script = ("import functools, json, sys\nfrom rmpc_jax.study import cluster\n"
              f"cluster.run_chunks = functools.partial(cluster.run_chunks, runtime_env=json.loads({faults!r}))\n"
              "from experiments import sim_eval\nsim_eval.main(sys.argv[1:])\n")  # fmt: skip
    with open(log, "w") as f:
        driver = subprocess.Popen([sys.executable, "-c", script, *ARGS, "--cluster", "ray",
                                   "--address", nodes.address, "--out", str(out)],
                                  cwd=ROOT, env=dict(os.environ, JAX_PLATFORMS="cpu"),
                                  stdout=f, stderr=subprocess.STDOUT)  # fmt: skip
        try:
            _until(lambda: len(_waiting(hold)) == 1 and _rows(out) == 11 or driver.poll() is not None)
        finally:
            driver.send_signal(signal.SIGKILL)
            driver.wait()
    assert len(_waiting(hold)) == 1 and _rows(out) == 11, log.read_text()[-3000:]
    (hold / "go").touch()  # the dead driver's task, if Ray has not ended it yet, ends now
    return out


@pytest.fixture(scope="module")
def client_run(ray_cluster, killed, tmp_path_factory):
    """The killed run resumed through Ray Client, the code shipped; both chunks fail.

    Returns:
      ``(folder, message, (package, assets))``: the run's folder, the driver's failure
      message, where a worker of the run found ``rmpc_jax`` and whether ``assets/`` was there.
    """
    import ray

    _, port = ray_cluster
    out = tmp_path_factory.mktemp("client") / "run"
    shutil.copytree(killed, out)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(cluster, "run_chunks", functools.partial(
            cluster.run_chunks, retries=1,
            runtime_env=_faults(raise_on=[["mpc", 2]], exit_on=[["mpc", 7]])))  # fmt: skip
        try:
            with pytest.raises(SystemExit) as e:
                run_study(EvalConfig.from_flags(**FLAGS, cluster="ray", address=f"ray://127.0.0.1:{port}",
                                     ship_code=True, resume=out), progress=False)  # fmt: skip
            assert cluster._client_mode(ray)

            def where():
                import rmpc_jax
                from rmpc_jax.library import ASSETS_DIR

                return rmpc_jax.__file__, ASSETS_DIR.is_dir()

            package = ray.get(ray.remote(where).remote())
        finally:
            ray.shutdown()
    return out, str(e.value), package


@pytest.fixture(scope="module")
def joined(ray_cluster, client_run):
    """This process as a driver of the cluster, after the Ray Client session (one at a time)."""
    import ray

    ray.init(address=ray_cluster[0].address)
    yield
    ray.shutdown()


def _episodes(folder):
    """``{(scene, method): row less NOT_COMPARED}``, checking no pair appears twice."""
    path = folder / store.EPISODES
    rows = [json.loads(x) for x in path.read_text().splitlines()] if path.exists() else []
    keys = [store.episode_key(r) for r in rows]
    assert len(set(keys)) == len(keys), "a (scene, method) pair appears twice"
    return {store.episode_key(r): {k: v for k, v in r.items() if k not in NOT_COMPARED} for r in rows}


def _faults(**faults):
    return {"env_vars": {cluster.FAULTS_ENV: json.dumps(faults)}}


def _until(what, limit=300.0):
    """Wait until ``what()`` is true; fail after ``limit`` seconds."""
    t0 = time.monotonic()
    while not what():
        assert time.monotonic() - t0 < limit, f"waited {limit:g} s"
        time.sleep(0.2)


def _waiting(folder):
    """The notes of the tasks waiting in ``folder`` (cluster.FAULTS_ENV, wait_after)."""
    return [json.loads(p.read_text()) for p in folder.glob("[0-9]*")]


def _rows(folder):
    """The complete rows a driver has appended to ``folder`` so far."""
    path = folder / store.EPISODES
    return path.read_bytes().count(b"\n") if path.exists() else 0


def _has(folder, pair):
    """Whether the driver has appended the row of ``pair`` (complete lines only) to ``folder``."""
    lines = (folder / store.EPISODES).read_bytes().split(b"\n")[:-1]
    return any(store.episode_key(json.loads(x)) == pair for x in lines)


def test_a_killed_driver_keeps_its_rows_and_resumes_locally(killed, reference, tmp_path):
    before = _episodes(killed)
    assert set(before) == WANTED - {(s, "mpc") for s in (2, 3, 4, 6, 7)}  # one row of mpc's (1, ...)
    assert before == {k: reference[k] for k in before}  # rmpc's included, made on the cluster
    local = tmp_path / "local"
    shutil.copytree(killed, local)
    run_study(EvalConfig.from_flags(**FLAGS, resume=local), progress=False)
    assert _episodes(local) == reference


def test_failures_through_ray_client_are_listed(client_run, killed):
    out, message, (package, assets) = client_run
    lines = message.splitlines()
    assert lines[0] == "sim_eval: 2 of 2 Ray chunks failed:", message
    raised, died = sorted(lines[1:3])  # listed as they failed, in no fixed order
    assert raised == (f"  {BIG}[2, 3, 4, 6]: RuntimeError: fault injected ({cluster.FAULTS_ENV}): "
                      "raise_on [['mpc', 2]]"), message  # fmt: skip
    assert re.fullmatch(rf"  {BIG}\[7\]: retries spent \(2 attempts\): WorkerCrashedError: .+", died), message
    assert f"rerun with --resume {out}" in message
    # The workers ran the shipped copy of this checkout, assets included.
    assert "runtime_resources" in package and not package.startswith(str(ROOT)) and assets
    assert _episodes(out) == _episodes(killed)  # nothing appended


def test_a_node_removed_mid_stream(ray_cluster, client_run, reference, joined, tmp_path,
                                   monkeypatch, capsys):  # fmt: skip
    """The run resumed on Ray: the node under mpc's chunk of (2, 3, 4, 6) goes once it sent a row."""
    nodes, _ = ray_cluster
    hold = tmp_path / "hold"
    hold.mkdir()
    folder = tmp_path / "run"
    shutil.copytree(client_run[0], folder)
    monkeypatch.setattr(cluster, "run_chunks", functools.partial(
        cluster.run_chunks, runtime_env=_faults(wait_after=[1, str(hold), ["mpc", 2]])))  # fmt: skip
    errors = []

    def drive():
        try:
            run_study(EvalConfig.from_flags(**FLAGS, cluster="ray", resume=folder), progress=False)
        except BaseException as e:  # noqa: BLE001 (handed to the test's thread)
            errors.append(e)

    capsys.readouterr()
    thread = threading.Thread(target=drive)
    try:
        thread.start()
        _until(lambda: len(_waiting(hold)) == 1 and _has(folder, (2, "mpc")) or not thread.is_alive())
        (note,) = _waiting(hold)
        assert (note["scenes"], note["sent"]) == ([2, 3, 4, 6], 1)
        nodes.remove_node(next(n for n in nodes.worker_nodes if n.node_id == note["node"]))
        (hold / "go").touch()
        thread.join(240)
    finally:
        (hold / "go").touch()
    assert not thread.is_alive() and not errors, errors
    assert _episodes(folder) == reference
    err = capsys.readouterr().err
    assert re.search(rf"Ray chunk {BIG}\[2, 3, 4, 6\]: NodeDiedError: .*; running its 3 scenes "
                     r"left again \(attempt 2 of 4\)", err), err  # fmt: skip
