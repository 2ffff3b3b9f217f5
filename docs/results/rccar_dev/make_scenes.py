"""Dev car scenes: seeds START..START+200 (< 1_000_000), the two commonest templates, PER each."""
import collections, json, sys
from rmpc_jax.scene import random_scene
out, start, per = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
extra = dict(a.split("=") for a in sys.argv[4:])
sc = [random_scene(s, num_objects=3, robot="rccar", **extra) for s in range(start, start + 200)]
assert start + 200 < 1_000_000
cnt = collections.Counter(s.template_key() for s in sc)
top = [k for k, _ in cnt.most_common(2)]
sel = [s for k in top for s in [x for x in sc if x.template_key() == k][:per]]
json.dump([s.to_dict() for s in sel], open(out, "w"))
print(cnt.most_common(4), len(sel))
