"""Print one line per episode of episodes.jsonl.gz: success, steps, collision steps, how far the can moved."""
import gzip, json, math, pathlib

here = pathlib.Path(__file__).parent
can = json.loads((here / "scenes.json").read_text())[0]["objects"][1]
for line in gzip.open(here / "episodes.jsonl.gz", "rt"):
    r = json.loads(line)
    x, y = r["objects_final"][1][:2]
    print(f"{r['variant']:6s} seed {r['seed_run']}  success {r['success']!s:5s} steps {r['steps']:3d}  "
          f"collision steps {r['collision_events']:2d}  can moved {100 * math.hypot(x - can['x'], y - can['y']):4.1f} cm  "
          f"final distance {r['final_distance']:.3f} m")
