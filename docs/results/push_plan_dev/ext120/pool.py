"""Pool run folders of one method and configuration into one folder for ``experiments.compare``.

``python pool.py OUT DIR [DIR ...]``: OUT gets the first folder's ``config.json``, the scenes of
all folders in order (``scenes.json``) and their rows with each row's ``scene`` index moved by
the scenes before it (``episodes.jsonl``); rows are matched across runs by their ``seed``.
Refuses folders whose configs differ in anything but the scenes (``scene_seeds``, ``scenes``),
the folder and the code (a key that one config lacks, written before it existed, matches a
false or empty value).
"""

import gzip
import json
import pathlib
import sys

SAME_BUT = {"scene_seeds", "scenes", "out", "resume", "code", "code_history", "hosts", "allow_code_change"}


def same(a: dict, b: dict, key: str) -> bool:
    """Whether two configs agree on ``key``; a key only one has must be false or empty there."""
    if key in a and key in b:
        return a[key] == b[key]
    return not (a.get(key) or b.get(key))


def rows(folder: pathlib.Path) -> list[dict]:
    """The folder's rows, from ``episodes.jsonl`` or its gzipped copy."""
    p = folder / "episodes.jsonl"
    text = p.read_text() if p.exists() else gzip.open(str(p) + ".gz", "rt").read()
    return [json.loads(line) for line in text.splitlines() if line.strip()]


def main(out: str, *folders: str) -> None:
    """Write the pooled folder."""
    out_dir, dirs = pathlib.Path(out), [pathlib.Path(f) for f in folders]
    configs = [json.loads((d / "config.json").read_text()) for d in dirs]
    for d, c in zip(dirs[1:], configs[1:]):
        diff = {k for k in set(c) | set(configs[0]) if k not in SAME_BUT and not same(c, configs[0], k)}
        if diff:
            raise SystemExit(f"{d}: its config differs from {dirs[0]}'s in {sorted(diff)}")
    scenes, pooled = [], []
    for d in dirs:
        for r in rows(d):
            pooled.append({**r, "scene": r["scene"] + len(scenes)})
        scenes += json.loads((d / "scenes.json").read_text())
    out_dir.mkdir(parents=True)
    (out_dir / "config.json").write_text(json.dumps({**configs[0], "scene_seeds": None, "scenes": len(scenes)}))
    (out_dir / "scenes.json").write_text(json.dumps(scenes))
    (out_dir / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in pooled))
    print(f"{out_dir}: {len(pooled)} rows of {len(scenes)} scenes from {len(dirs)} folders")


if __name__ == "__main__":
    main(*sys.argv[1:])
