"""Development scenes for fitting the episode budget of ``--steps auto``: 3-object pusher
scenes of the most common template among the first 200 seeds from --start, 12 on the
study's 1.2 m x 0.9 m table and 12 on a 2 m x 2 m table (the robot anywhere free)."""
import argparse, collections, json
from rmpc_jax.scene import random_scene
from rmpc_jax.scene import Workspace
ap = argparse.ArgumentParser(); ap.add_argument("--start", type=int, required=True)
ap.add_argument("--out", required=True); ap.add_argument("--per", type=int, default=12)
a = ap.parse_args()
out = []
for i, ws in enumerate([None, Workspace((-1.0, 1.0), (-1.0, 1.0))]):
    seeds = range(a.start + 1000 * i, a.start + 1000 * i + 200)
    scenes = [(s, random_scene(s, num_objects=3, workspace=ws)) for s in seeds]
    common = collections.Counter(sc.template_key() for _, sc in scenes).most_common(1)[0][0]
    pick = [(s, sc) for s, sc in scenes if sc.template_key() == common][: a.per]
    print(ws, [s for s, _ in pick])
    out += [sc.to_dict() for _, sc in pick]
json.dump(out, open(a.out, "w"))
