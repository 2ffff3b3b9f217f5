"""The study folder's store: appends, torn lines, exactly-once, config and resume checks."""

import json
import multiprocessing

import pytest

from rmpc_jax.study import provenance, store
from rmpc_jax.study.store import EpisodeStore


def _row(scene, method="rmp", **kw):
    return {"scene": scene, "method": method, "steps": 3, **kw}


def test_append_then_read_back(tmp_path):
    path = tmp_path / "episodes.jsonl"
    s = EpisodeStore(path)
    assert s.rows == [] and s.done == set() and not path.exists()
    assert s.append(_row(0)) and s.append(_row(1)) and s.append(_row(0, "direct"))
    rows, done = store.read_done(path)
    assert rows == [_row(0), _row(1), _row(0, "direct")]
    assert done == {(0, "rmp"), (1, "rmp"), (0, "direct")}
    assert path.read_text().count("\n") == 3


@pytest.mark.parametrize("cut", [1, 20, -1])
def test_a_torn_last_line_is_cut_before_the_next_append(tmp_path, cut):
    """A killed writer leaves part of a line; cut=-1: all of it but the newline."""
    path = tmp_path / "episodes.jsonl"
    good = json.dumps(_row(0)) + "\n"
    torn = json.dumps(_row(1))
    path.write_text(good + torn[:cut] if cut > 0 else good + torn)
    s = EpisodeStore(path)
    assert s.done == {(0, "rmp")}
    assert path.read_text() == good  # cut on open
    assert s.append(_row(1, extra=True))
    assert [json.loads(x) for x in path.read_text().splitlines()] == [_row(0), _row(1, extra=True)]


def test_a_pair_is_written_once_whoever_writes_it(tmp_path):
    path = tmp_path / "episodes.jsonl"
    a, b = EpisodeStore(path), EpisodeStore(path)  # two processes' views, opened together
    assert a.append(_row(0))
    assert not b.append(_row(0, other=True))  # b sees a's row under the lock
    assert b.done == {(0, "rmp")} and b.rows == [_row(0)]
    assert b.append(_row(1))
    assert a.refresh().rows == [_row(0), _row(1)]
    assert len(path.read_text().splitlines()) == 2


def _writer(path, k):
    s = EpisodeStore(path)
    for scene in range(30):
        s.append(_row(scene, "m", writer=k))


def test_concurrent_processes_write_every_pair_exactly_once(tmp_path):
    path = tmp_path / "episodes.jsonl"
    ctx = multiprocessing.get_context("spawn")  # no fork: JAX may hold threads here
    procs = [ctx.Process(target=_writer, args=(path, k)) for k in range(4)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
        assert p.exitcode == 0
    rows = [json.loads(x) for x in path.read_text().splitlines()]  # every line whole
    assert sorted(r["scene"] for r in rows) == list(range(30))


def test_new_run_refuses_a_folder_that_holds_one(tmp_path):
    store.check_new_folder(tmp_path)  # empty: fine
    store.check_new_folder(tmp_path / "not_yet")  # missing: fine
    (tmp_path / "episodes.jsonl").write_text("")
    store.check_new_folder(tmp_path)  # an empty episodes file is no run
    (tmp_path / "episodes.jsonl").write_text(json.dumps(_row(0)) + "\n")
    with pytest.raises(ValueError, match=rf"--resume {tmp_path}.*another folder"):
        store.check_new_folder(tmp_path)
    (tmp_path / "episodes.jsonl").unlink()
    store.write_config(tmp_path, {"steps": 6})
    with pytest.raises(ValueError, match="already holds a run"):
        store.check_new_folder(tmp_path)


def test_config_round_trip_and_resume_checks(tmp_path):
    with pytest.raises(ValueError, match="holds no sim_eval run"):
        store.read_config(tmp_path)
    (tmp_path / "config.json").write_text("{not json")
    with pytest.raises(ValueError, match="cannot read"):
        store.read_config(tmp_path)
    saved = {"steps": 6, "seed": 0, "methods": ["rmp", "direct"], "scenes_file": "s.json",
             "workers": 4, "samples": 16}  # fmt: skip
    store.write_config(tmp_path, saved)
    assert store.read_config(tmp_path) == saved
    assert [p.name for p in tmp_path.iterdir()] == ["config.json"]  # no temporary left
    flags = store.saved_flags(saved)
    assert flags["methods"] == "rmp,direct" and str(flags["scenes_file"]) == "s.json"
    assert "workers" not in flags  # scheduling is the resumed run's own choice
    store.check_resume(saved, {**saved, "workers": 1, "methods": ["rmp"]}, tmp_path)
    with pytest.raises(ValueError, match=r"--samples was 16, now 32; --steps was 6, now 7"):
        store.check_resume(saved, {**saved, "steps": 7, "samples": 32}, tmp_path)


def test_code_fingerprint_follows_the_source(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "a.py").write_text("x = 1\n")
    (pkg / "sub" / "b.py").write_text("y = 2\n")
    (pkg / "notes.txt").write_text("not code")
    first = provenance.source_digest(pkg)
    assert first == provenance.source_digest(pkg) and len(first) == 64
    (pkg / "notes.txt").write_text("changed, still not code")
    assert provenance.source_digest(pkg) == first
    (pkg / "sub" / "b.py").write_text("y = 3\n")
    assert provenance.source_digest(pkg) != first
    (pkg / "sub" / "b.py").write_text("y = 2\n")
    (pkg / "sub" / "b.py").rename(pkg / "b.py")  # same bytes, another path
    assert provenance.source_digest(pkg) != first
    assert provenance.git_state(tmp_path) == (None, None)  # not a git checkout
    code = provenance.code_version()
    assert set(code) == {"source_sha256", "mujoco", "jax", "jaxlib", "commit", "dirty"}
    assert code == provenance.code_version()  # nothing in it changes between two calls


def test_resume_checks_the_recorded_code(tmp_path):
    code = {"source_sha256": "a" * 64, "mujoco": "3.17.0", "jax": "0.10.2", "jaxlib": "0.10.2",
            "commit": "c" * 40, "dirty": False}  # fmt: skip
    # Same fingerprint, another commit (a docs-only commit): resumed, nothing recorded.
    assert provenance.check_code({"code": code}, {**code, "commit": "d" * 40, "dirty": True},
                                 tmp_path, 7) == ([], None)  # fmt: skip
    for change in ({"source_sha256": "b" * 64}, {"mujoco": "3.18.0"}, {"jaxlib": "0.10.3"}):
        new = {**code, **change}
        with pytest.raises(ValueError, match="--allow-code-change") as e:
            provenance.check_code({"code": code}, new, tmp_path, 7)
        assert next(iter(change)) in str(e.value) and "7 episodes" in str(e.value)
        history, warning = provenance.check_code({"code": code, "code_history": [{"x": 1}]}, new,
                                                 tmp_path, 7, allow=True)  # fmt: skip
        assert history == [{"x": 1}, {**code, "until_episode": 7}]
        assert "--allow-code-change" in warning
    # A run written before the code was recorded: resumed with a warning, the gap recorded.
    history, warning = provenance.check_code({}, code, tmp_path, 120)
    assert history == [{"source_sha256": None, "until_episode": 120}]
    assert "records no code version" in warning


CPUINFO = """processor\t: 0
vendor_id\t: AuthenticAMD
cpu family\t: 23
model\t\t: 49
model name\t: AMD EPYC 7B12
flags\t\t: fpu sse4_2 avx avx2 fma
processor\t: 1
model name\t: another core
"""


def test_host_names_the_cpu_and_its_vector_extensions():
    h = provenance.host(CPUINFO)
    assert h["cpu"] == "AMD EPYC 7B12" and h["cpu_family_model"] == "23/49"  # the first core's
    assert h["isa"] == ["sse4_2", "avx", "avx2", "fma"]  # no avx512f on this one
    arm = provenance.host("model name\t: \nFeatures\t: fp asimd sve\n")
    assert arm["isa"] == ["asimd", "sve"] and arm["cpu_family_model"] is None
    hosts = provenance.hosts_after({"hosts": [{"cpu": "earlier", "from_episode": 0}]}, 7)
    assert [x["from_episode"] for x in hosts] == [0, 7] and hosts[0]["cpu"] == "earlier"
    assert hosts[1]["started"].endswith("Z") and provenance.hosts_after(None, 0)[0]["from_episode"] == 0
