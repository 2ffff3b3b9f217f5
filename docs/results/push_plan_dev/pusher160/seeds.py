import json, sys
from rmpc_jax.scene import random_scene
from rmpc_jax.scene.geometry import straight_push_blocked
start, n_obs, n_clear = 300000, 120, 40
obs, clear = [], []
s = start
while len(obs) < n_obs or len(clear) < n_clear:
    sc = random_scene(s, num_objects=3, robot="pusher")
    (obs if straight_push_blocked(sc) else clear).append(s)
    s += 1
json.dump(obs[:n_obs], open("/work/runs/s66/pusher_obstacle120.json", "w"))
json.dump(clear[:n_clear], open("/work/runs/s66/pusher_clear40.json", "w"))
print("drawn", s - start, "obstacle", len(obs), "clear", len(clear))
