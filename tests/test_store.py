"""The study folder's store: appends, torn lines, exactly-once, config and resume checks."""

import json
import multiprocessing
import os

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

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
    assert path.read_text() == good + (torn[:cut] if cut > 0 else torn)  # opening only reads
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
    assert set(code) == {*provenance.COMPARED, "commit", "dirty"}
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


# ----------------------------------------------------------------------------- damaged files


def test_a_blank_line_mid_file_loses_nothing(tmp_path):
    """Row 0, a blank line, rows 1-3: all four rows, and the file as it was."""
    path = tmp_path / "episodes.jsonl"
    text = json.dumps(_row(0)) + "\n\n" + "".join(json.dumps(_row(i)) + "\n" for i in (1, 2, 3))
    path.write_text(text)
    s = EpisodeStore(path)
    assert [r["scene"] for r in s.rows] == [0, 1, 2, 3]
    assert path.read_text() == text
    assert s.append(_row(4)) and path.read_text() == text + json.dumps(_row(4)) + "\n"


@pytest.mark.parametrize("bad, match", [
    ("{not json", "not a JSON line"),
    ("[1, 2]", "expected a JSON object.*list"),
    ('{"scene": 1}', "needs an integer 'scene' and a string 'method'"),
    ('{"scene": "1", "method": "rmp"}', "needs an integer 'scene'"),
])  # fmt: skip
def test_a_damaged_line_mid_file_is_an_error_naming_file_and_line(tmp_path, bad, match):
    path = tmp_path / "episodes.jsonl"
    text = json.dumps(_row(0)) + "\n" + bad + "\n" + json.dumps(_row(1)) + "\n"
    path.write_text(text)
    for call in (lambda: EpisodeStore(path), lambda: store.read_done(path),
                 lambda: append_to(path)):  # fmt: skip
        with pytest.raises(ValueError, match=rf"episodes.jsonl:2: .*{match}"):
            call()
        assert path.read_text() == text  # never truncated


def append_to(path):
    return EpisodeStore(path).append(_row(9))


def test_append_refuses_a_row_that_is_not_json_or_not_a_row(tmp_path):
    s = EpisodeStore(tmp_path / "episodes.jsonl")
    with pytest.raises(ValueError, match="Out of range float"):
        s.append(_row(0, final_distance=float("nan")))
    with pytest.raises(ValueError, match="integer 'scene'"):
        s.append({"method": "rmp"})
    assert not (tmp_path / "episodes.jsonl").exists()


@pytest.mark.parametrize("change", ["replace", "shrink", "rewrite", "remove"])
def test_a_file_changed_under_an_open_store_is_refused(tmp_path, change):
    path = tmp_path / "episodes.jsonl"
    s = EpisodeStore(path)
    assert s.append(_row(0)) and s.append(_row(1))
    lines = path.read_text().splitlines(keepends=True)
    if change == "replace":  # e.g. an editor's save: a new file under the old name
        (tmp_path / "new").write_text("".join(lines))
        (tmp_path / "new").replace(path)
    elif change == "shrink":
        path.write_text(lines[0])
    elif change == "rewrite":  # same length, other bytes, same file
        with open(path, "r+") as f:
            f.seek(len(lines[0]))
            f.write(lines[1].replace("rmp", "mpc"))
    else:
        path.unlink()
    with pytest.raises(ValueError, match="while this run had it open"):
        s.refresh()
    with pytest.raises(ValueError, match="while this run had it open"):
        s.append(_row(2))


def test_a_failed_write_leaves_no_half_line(tmp_path, monkeypatch):
    """ENOSPC after part of the line: the part is cut, the error propagates, nothing is lost."""
    import errno

    path = tmp_path / "episodes.jsonl"
    s = EpisodeStore(path)
    assert s.append(_row(0))
    before = path.read_bytes()
    real = os.write

    def full_disk(fd, data):
        real(fd, bytes(data[:7]))
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(store.os, "write", full_disk)
    with pytest.raises(OSError, match="No space"):
        s.append(_row(1))
    monkeypatch.setattr(store.os, "write", real)
    assert path.read_bytes() == before and s.done == {(0, "rmp")}
    assert s.append(_row(1)) and EpisodeStore(path).rows == [_row(0), _row(1)]


# ----------------------------------------------------------------------------- crash consistency

FUZZ_WRITER = r"""
import json, os, sys
from rmpc_jax.study import store
path, writer, scenes, fault = sys.argv[1], int(sys.argv[2]), json.loads(sys.argv[3]), sys.argv[4]
real_write, real_fsync = os.write, os.fsync
s = store.EpisodeStore(path)
for n, scene in enumerate(scenes):
    row = {"scene": scene, "method": "m", "writer": writer, "pad": "x" * (scene % 7) * 40}
    last = n == len(scenes) - 1
    if last and fault == "kill_before_fsync":  # SIGKILL between write and fsync
        store.os.fsync = lambda fd: os.kill(os.getpid(), 9)
    if last and fault == "partial_then_kill":  # part of the line written, then SIGKILL
        store.os.write = lambda fd, data: (real_write(fd, bytes(data[: len(data) // 2])),
                                           os.kill(os.getpid(), 9))
    if last and fault == "enospc":
        def full(fd, data):
            real_write(fd, bytes(data[:5]))
            raise OSError(28, "No space left on device")
        store.os.write = full
    try:
        written = s.append(row)
    except OSError:
        store.os.write = real_write
        continue
    print(json.dumps({"ack": scene, "written": written, "line": json.dumps(row)}), flush=True)
"""


def _fuzz_round(path, plan, tmp_path):
    """Run writers as processes (``plan``: ``[(scenes, fault), ...]``); their acknowledgements."""
    import subprocess
    import sys

    script = tmp_path / "writer.py"
    script.write_text(FUZZ_WRITER)
    procs = [subprocess.Popen([sys.executable, str(script), str(path), str(k), json.dumps(scenes),
                               fault], stdout=subprocess.PIPE, text=True)  # fmt: skip
             for k, (scenes, fault) in enumerate(plan)]
    acks = []
    for pr in procs:
        out, _ = pr.communicate(timeout=120)
        acks += [json.loads(x) for x in out.splitlines()]
    return acks


@settings(max_examples=6, deadline=None, suppress_health_check=list(HealthCheck))
@given(plan=st.lists(st.tuples(st.lists(st.integers(0, 15), min_size=1, max_size=6, unique=True),
                               st.sampled_from(["none", "kill_before_fsync", "partial_then_kill",
                                                "enospc"])),  # fmt: skip
                     min_size=2, max_size=3),
       damage=st.sampled_from(["none", "blank_mid_file", "torn_tail"]))  # fmt: skip
def test_crash_consistency_fuzz(tmp_path_factory, plan, damage):
    """Writers killed between write and fsync or mid-line, or out of disk; damage between rounds.

    Blank lines and torn tails are left between the rounds. Every acknowledged row is in the
    file exactly once, byte for byte; opening never drops a complete line; every complete
    line is a row.
    """
    tmp_path = tmp_path_factory.mktemp("fuzz")
    path = tmp_path / "episodes.jsonl"
    acked: dict = {}
    for round_ in range(2):
        before = path.read_bytes() if path.exists() else b""
        EpisodeStore(path)  # opening
        assert (path.read_bytes() if path.exists() else b"") == before  # changes nothing
        for a in _fuzz_round(path, plan, tmp_path):
            if a["written"]:
                acked[a["ack"]] = a["line"]
        if round_ == 0 and damage == "blank_mid_file":  # a blank line before any torn tail
            text = path.read_bytes() if path.exists() else b""
            end = text.rfind(b"\n") + 1  # a newline after a torn tail would complete it
            path.write_bytes(text[:end] + b"\n" + text[end:])
        if round_ == 0 and damage == "torn_tail":
            with open(path, "a") as f:
                f.write('{"scene": 99, "meth')
    text = path.read_bytes()
    complete = text[: text.rfind(b"\n") + 1].decode().splitlines()
    rows = [line for line in complete if line.strip()]
    assert len({json.loads(x)["scene"] for x in rows}) == len(rows)  # each pair once
    for scene, line in acked.items():
        assert rows.count(line) == 1, scene  # acknowledged: present once, byte-identical
    s = EpisodeStore(path)
    assert [json.dumps(r) for r in s.rows] == rows  # every complete line read, none dropped


# ----------------------------------------------------------------------------- one driver a folder

LOCK_HOLDER = r"""
import sys, time
from rmpc_jax.study import store
with store.run_lock(sys.argv[1], ["sim_eval", "--out", sys.argv[1]]):
    print("held", flush=True)
    time.sleep(60)
"""


def test_a_second_driver_is_refused_naming_the_holder(tmp_path):
    import subprocess
    import sys

    folder = tmp_path / "run"
    holder = subprocess.Popen([sys.executable, "-c", LOCK_HOLDER, str(folder)],
                              stdout=subprocess.PIPE, text=True)  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(store.LockError, match=rf"in use by another sim_eval driver.*\"pid\": {holder.pid}"):
            with store.run_lock(folder):
                pass
    finally:
        holder.kill()
        holder.wait()
    with store.run_lock(folder):  # a killed holder frees the folder
        assert json.loads((folder / store.RUN_LOCK).read_text())["pid"] == os.getpid()
        with pytest.raises(store.LockError, match="in use"):  # and this process holds it now
            with store.run_lock(folder):
                pass
    assert (folder / store.RUN_LOCK).read_bytes() == b""  # let go: no holder named


def test_new_folders_started_in_one_second_are_two(tmp_path):
    base = tmp_path / "results" / "20261224-120000"
    assert store.new_folder(base) == base
    assert store.new_folder(base) == base.with_name(base.name + "-2")
    assert store.new_folder(base) == base.with_name(base.name + "-3")


def test_resume_refuses_other_scenes(tmp_path):
    from rmpc_jax.scene import random_scene

    items = [{"scene": i, "obj": random_scene(i, num_objects=2)} for i in range(3)]
    assert store.check_scenes(tmp_path, items) == []  # no scenes.json yet
    (tmp_path / store.SCENES).write_text(json.dumps([it["obj"].to_dict() for it in items[:2]]))
    assert len(store.check_scenes(tmp_path, items)) == 2  # more scenes than saved: fine
    assert len(store.check_scenes(tmp_path, items[:1])) == 2  # fewer: fine
    other = [items[0], {"scene": 1, "obj": random_scene(7, num_objects=2)}]
    with pytest.raises(ValueError, match=r"scene 1 of this run is not scene 1 of .*scenes.json"):
        store.check_scenes(tmp_path, other)
