"""Development scenes for the disturbance-weight test: for N in 3..6 objects, the first 12
seeds from --start whose template is the most common among N's first 200 seeds."""
import argparse, collections, json
from rmpc_jax.scene import random_scene
ap = argparse.ArgumentParser(); ap.add_argument("--start", type=int, required=True)
ap.add_argument("--out", required=True); ap.add_argument("--per", type=int, default=12)
a = ap.parse_args()
out = []
for n in range(3, 7):
    scenes = [(s, random_scene(s, num_objects=n)) for s in range(a.start + 1000 * n, a.start + 1000 * n + 200)]
    common = collections.Counter(sc.template_key() for _, sc in scenes).most_common(1)[0][0]
    pick = [(s, sc) for s, sc in scenes if sc.template_key() == common][: a.per]
    print(n, [s for s, _ in pick])
    out += [sc.to_dict() for _, sc in pick]
json.dump(out, open(a.out, "w"))
