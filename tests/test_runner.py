"""The study's worker processes (rmpc_jax.study.runner), with stand-in workers."""

import json
import sys

import pytest

from rmpc_jax.study import runner
from rmpc_jax.study.store import EPISODES

# A stand-in worker: appends one episode of method "b" for the scene named by its part
# (the flags run_workers adds end in "--part I/P --resume OUT"), then exits.
WORKER = """
import json, pathlib, sys
part, out = sys.argv[sys.argv.index("--part") + 1], pathlib.Path(sys.argv[-1])
with open(out / "episodes.jsonl", "a") as f:
    f.write(json.dumps({"scene": int(part.split("/")[0]), "method": "b"}) + "\\n")
"""


def test_the_progress_bar_counts_only_the_runs_own_episodes(tmp_path, capsys):
    """A folder with other methods' episodes: the bar counts the wanted pairs only."""
    rows = [{"scene": s, "method": "a"} for s in range(3)] + [{"scene": 0, "method": "b"}]
    (tmp_path / EPISODES).write_text("".join(json.dumps(r) + "\n" for r in rows))
    wanted = {(s, "b") for s in range(3)}
    runner.run_workers([sys.executable, "-c", WORKER], 2, tmp_path, wanted)
    bar = capsys.readouterr().err.replace("\r", "\n").strip().splitlines()[-1]
    # Scene 0 was done; the workers (parts 0 and 1) add scene 0 again and scene 1.
    assert "2/3" in bar, bar


def test_a_failed_worker_stops_the_study_and_names_the_logs(tmp_path):
    """A worker's nonzero exit becomes a SystemExit that points at its log."""
    with pytest.raises(SystemExit, match=r"workers \[0, 1\] failed; see .*worker\*\.log"):
        runner.run_workers([sys.executable, "-c", "raise SystemExit(2)"], 2, tmp_path, set())


def test_a_resumed_run_shares_what_is_left_of_each_unit():
    """Four templates of one method, nearly done but for two: each part gets one of them.

    The case of a resumed study (2026-12-20): shared by the units' whole sizes, one worker
    got 87 of the 89 episodes left and the other 2.
    """
    sizes = {"a": 193, "b": 151, "c": 100, "d": 56}
    left_of = {"a": 44, "b": 2, "c": 6, "d": 37}
    scenes, done, first = {}, set(), 0
    for t, n in sizes.items():
        scenes[t] = list(range(first, first + n))
        done |= {(s, "direct") for s in scenes[t][left_of[t]:]}
        first += n
    units = [("direct", t, n) for t, n in sizes.items()]
    left = runner.units_left(units, scenes, done)
    assert [n for _, _, n in left] == [44, 2, 6, 37]

    def shares(owner):
        return sorted(sum(n for (_, _, n), o in zip(left, owner) if o == p) for p in (0, 1))

    assert shares(runner.assign_units(left, 2)) == [43, 46]  # a, b | d, c
    assert shares(runner.assign_units(units, 2)) == [8, 81]  # by the whole sizes: a, d | b, c
    assert runner.assign_units(runner.units_left(units, scenes, set()), 2) == runner.assign_units(
        units, 2)  # nothing done: the sizes themselves


def test_workers_are_told_the_head_of_the_file(tmp_path):
    """``--part I/P/N``: N is the number of episodes the file held when the workers started."""
    rows = [{"scene": s, "method": "a"} for s in range(3)]
    (tmp_path / EPISODES).write_text("".join(json.dumps(r) + "\n" for r in rows))
    record = (
        "import pathlib, sys\n"
        "part, out = sys.argv[sys.argv.index('--part') + 1], pathlib.Path(sys.argv[-1])\n"
        "(out / ('part_' + part.split('/')[0])).write_text(part)\n"
    )
    runner.run_workers([sys.executable, "-c", record], 2, tmp_path, set())
    assert [(tmp_path / f"part_{i}").read_text() for i in (0, 1)] == ["0/2/3", "1/2/3"]
