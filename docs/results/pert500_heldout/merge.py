"""Merge sim_eval runs of one study that ran different methods into one run folder.

    python docs/results/pert500_heldout/merge.py OUT SCENES RUN:METHODS [RUN:METHODS ...]

Each RUN is a folder resumed from the same run (same ``config.json`` resume keys); its rows
of the listed METHODS (comma-separated) on the first SCENES scenes are kept. A (scene,
method) episode found in two runs must be the same row (the episodes the runs were resumed
from). OUT gets the first run's ``config.json`` with every method and ``scenes`` SCENES, so
that ``sim_eval --resume OUT`` finds every episode done and writes the summary and figures.
"""

import json
import pathlib
import sys

from rmpc_jax.study import store
from rmpc_jax.study.compare import read_rows


def main(argv):
    """Merge the runs named in ``argv`` (the module docstring)."""
    out, scenes, runs = pathlib.Path(argv[0]), int(argv[1]), [a.split(":") for a in argv[2:]]
    if not runs:
        raise SystemExit(__doc__)
    if (out / store.EPISODES).exists():
        raise SystemExit(f"{out}: already holds {store.EPISODES}")
    configs = [store.read_config(pathlib.Path(run)) for run, _ in runs]
    for (run, _), cfg in zip(runs, configs):
        store.check_resume(configs[0], cfg, pathlib.Path(run))
    rows: dict = {}
    for run, methods in runs:
        keep = set(methods.split(","))
        for row in read_rows(pathlib.Path(run) / store.EPISODES):  # read only
            if row["method"] not in keep or row["scene"] >= scenes:
                continue
            key = store.episode_key(row)
            if key in rows and rows[key] != row:
                raise SystemExit(f"{run}: episode {key} differs from the one already merged")
            rows.setdefault(key, row)
    out.mkdir(parents=True, exist_ok=True)
    methods = list(dict.fromkeys(m for _, ms in runs for m in ms.split(",")))
    config = {**configs[0], "scenes": scenes, "methods": methods}
    store.write_config(out, config)
    with open(out / store.EPISODES, "w") as f:
        for row in sorted(rows.values(), key=lambda r: (r["scene"], methods.index(r["method"]))):
            f.write(json.dumps(row) + "\n")
    print(f"{out}: {len(rows)} episodes of {', '.join(methods)}")


if __name__ == "__main__":
    main(sys.argv[1:])
