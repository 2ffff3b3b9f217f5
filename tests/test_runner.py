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
