"""Print a dev_eval.py episode every N steps: the car's pose, the target's, and how they line up.

usage: python trace.py SCENES.json RUN.npz SCENE [EVERY]
"""
import json, sys
import numpy as np
scenes = json.load(open(sys.argv[1])); z = np.load(sys.argv[2]); i = int(sys.argv[3])
every = int(sys.argv[4]) if len(sys.argv) > 4 else 10
s = scenes[i]; g = np.array([s["goal"]["x"], s["goal"]["y"]])
rob, tgt, d = z[f"robot_{i}"], z[f"target_{i}"], z[f"dist_{i}"]
print("goal", g, "objects", [(o["category"], round(o["x"], 2), round(o["y"], 2)) for o in s["objects"]])
for t in range(0, len(d), every):
    x, y, psi = rob[t]; tx, ty, tpsi = tgt[t]
    u = g - np.array([tx, ty]); u /= np.linalg.norm(u) + 1e-9
    rel = np.array([tx - x, ty - y]); h = np.array([np.cos(psi), np.sin(psi)])
    ahead = rel @ h; lat = h[0] * rel[1] - h[1] * rel[0]
    herr = np.degrees(np.arctan2(h[0] * u[1] - h[1] * u[0], h @ u))
    sp = np.linalg.norm(rob[min(t + 1, len(d) - 1), :2] - rob[t, :2]) / 0.1
    print(f"t={t:3d} d={d[t]:.3f} car=({x:+.2f},{y:+.2f},{np.degrees(psi):+5.0f}) v={sp:.2f} tgt ahead {ahead:+.2f} lat {lat:+.3f} "
          f"heading-vs-push {herr:+5.0f} deg")
