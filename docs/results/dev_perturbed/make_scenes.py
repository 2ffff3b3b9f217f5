"""Development scenes for the perturbed-world ablations: the two most common 3-object templates
among development seeds 300000..300399, the first 12 scenes of each (24 scenes)."""
import collections, json, sys
from rmpc_jax.scene import random_scene
seeds = range(300000, 300400)
scenes = {s: random_scene(s, num_objects=3) for s in seeds}
count = collections.Counter(sc.template_key() for sc in scenes.values())
keep = [t for t, _ in count.most_common(2)]
out = []
for t in keep:
    out += [scenes[s].to_dict() for s in seeds if scenes[s].template_key() == t][:12]
print(len(out), [count[t] for t in keep], file=sys.stderr)
json.dump(out, open(sys.argv[1], "w"))
