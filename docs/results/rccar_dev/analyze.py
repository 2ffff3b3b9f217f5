import json, sys, numpy as np
scenes = json.load(open(sys.argv[1]))
z = np.load(sys.argv[2])
n = len(scenes)
for i in range(n):
    d = z[f"dist_{i}"]; tgt = z[f"target_{i}"]; rob = z[f"robot_{i}"]
    moved_t = np.linalg.norm(tgt[:, :2] - tgt[0, :2], axis=1)
    first = int(np.argmax(moved_t > 0.01)) if (moved_t > 0.01).any() else -1
    s = scenes[i]
    print(f"{i:2d} succ={int(z[f'success_{i}'])} steps={int(z[f'steps_{i}']):3d} d0={d[0]:.2f} dmin={d.min():.2f} final={z[f'final_{i}']:.2f} "
          f"touch@{first:4d} coll={float(z[f'coll_{i}']):.3f} start_d={np.hypot(s['robot']['x']-s['objects'][0]['x'], s['robot']['y']-s['objects'][0]['y']):.2f}")
