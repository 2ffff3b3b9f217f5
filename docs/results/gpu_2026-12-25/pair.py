"""Issue #59's 48-scene development slice: the Warp rows paired with MJX-JAX's by scene.

The Warp side is three runs of 16 seeds, MJX-JAX's one run of 48; the scenes of both are checked
the same. ``python pair.py DIR``, DIR holding mjx48/ and warp0/ .. warp2/ as they came back.
"""

import json
import pathlib
import sys

from scipy.stats import binomtest, wilcoxon

root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else ".")


def rows(run):
    """One run's rows by scene (the scene as canonical JSON)."""
    scenes = json.loads((root / run / "scenes.json").read_text())
    out = {}
    for line in (root / run / "episodes.jsonl").read_text().splitlines():
        r = json.loads(line)
        out[json.dumps(scenes[r["scene"]], sort_keys=True)] = r
    return out


mjx = rows("mjx48")
warp = {}
for i in range(3):
    warp.update(rows(f"warp{i}"))
assert mjx.keys() == warp.keys() and len(mjx) == 48, "the two sides ran other scenes"
pairs = [(mjx[k], warp[k]) for k in mjx]
both = [(a, b) for a, b in pairs if a["success"] and b["success"]]
only_m = sum(a["success"] and not b["success"] for a, b in pairs)
only_w = sum(b["success"] and not a["success"] for a, b in pairs)
same = sum(a["steps"] == b["steps"] and a["final_distance"] == b["final_distance"] for a, b in pairs)
print(f"scenes {len(pairs)}; success MJX-JAX {sum(a['success'] for a, _ in pairs)}, Warp {sum(b['success'] for _, b in pairs)}")
print(f"discordant: MJX-JAX only {only_m}, Warp only {only_w}, exact McNemar p = "
      f"{binomtest(min(only_m, only_w), only_m + only_w).pvalue if only_m + only_w else 1.0:.3g}")
sm, sw = [a["steps"] for a, _ in both], [b["steps"] for _, b in both]
print(f"both solve {len(both)}: steps {sum(sm) / len(sm):.1f} against {sum(sw) / len(sw):.1f}, Wilcoxon p = "
      f"{wilcoxon(sm, sw).pvalue if any(x != y for x, y in zip(sm, sw)) else 1.0:.3g}")
cm = sum(a["collision_events"] for a, _ in both)
cw = sum(b["collision_events"] for _, b in both)
print(f"collision events where both solve: MJX-JAX {cm}, Warp {cw}; "
      f"mean collision ratio {sum(a['collision_ratio'] for a, _ in both) / len(both):.4f} against "
      f"{sum(b['collision_ratio'] for _, b in both) / len(both):.4f}")
print(f"episodes with the same steps and final distance: {same} of {len(pairs)}")
print(f"wall per episode: MJX-JAX {sum(a['wall_s'] for a, _ in pairs) / 48:.1f} s (batched by template), "
      f"Warp {sum(b['wall_s'] for _, b in pairs) / 48:.1f} s (one scene a call, three processes on one GPU)")
