import json
from rmpc_jax.scene import random_scene
from rmpc_jax.scene.geometry import straight_push_blocked
start, n_obs, n_clear = 300219, 120, 40
obs, clear = [], []
s = start
while len(obs) < n_obs or len(clear) < n_clear:
    sc = random_scene(s, num_objects=3, robot="pusher")
    (obs if straight_push_blocked(sc) else clear).append(s)
    s += 1
dev = set(json.load(open("/work/main/docs/results/push_plan_dev/pusher160/dev160_seeds.json")))
o, c = obs[:n_obs], clear[:n_clear]
assert not (set(o) | set(c)) & dev
json.dump(o, open("/work/runs/s67/conf_obstacle120.json", "w"))
json.dump(c, open("/work/runs/s67/conf_clear40.json", "w"))
json.dump(o + c, open("/work/runs/s67/conf160.json", "w"))
print("drawn", s - start, "obstacle", len(obs), "clear", len(clear), "max", max(o + c))
