"""Paired comparison of RMPC search settings on a scenes file, ideal (MJX) world.

Each config runs every scene; scenes are grouped by template and each template's scenes
run as one batched episode (run_episodes' vmap) with the look-ahead on backend=<backend>.
Planner key of scene i: fold_in(PRNGKey(seed), 1000 * i) (sim_eval's, method index 0),
the same for every config. Appends one JSON line per (config, scene) to --out.
"""
import argparse, json, time, collections, pathlib
import jax, jax.numpy as jnp, numpy as np
from rmpc_jax.scene import Scene, compile_scene
from rmpc_jax.planners import make_planner, scene_params
from rmpc_jax.loop import jit_episode, stack_params


def parse(cfg: str) -> tuple[str, dict]:
    name, _, rest = cfg.partition(":")
    kw = {}
    for item in filter(None, rest.split(",")):
        k, v = item.split("=")
        kw[k] = v if k in ("search", "backend") else (float(v) if "." in v else int(v))
    return name, kw


ap = argparse.ArgumentParser()
ap.add_argument("--scenes-file", default="/tmp/h6b/scenes.json")
ap.add_argument("--configs", nargs="+", required=True, help="name:samples=32,search=cem,...")
ap.add_argument("--steps", type=int, default=80)
ap.add_argument("--seed", type=int, default=0)
ap.add_argument("--backend", default="c")
ap.add_argument("--limit", type=int, default=0)
ap.add_argument("--out", required=True)
a = ap.parse_args()
raw = json.load(open(a.scenes_file))
if a.limit:
    raw = raw[: a.limit]
compiled = [compile_scene(Scene.from_dict(r)) for r in raw]
groups = collections.defaultdict(list)
for i, c in enumerate(compiled):
    groups[c.template].append(i)
out = pathlib.Path(a.out)
done = set()
if out.exists():
    done = {(r["config"], r["scene"]) for r in map(json.loads, out.read_text().splitlines())}
for cfg in a.configs:
    name, kw = parse(cfg)
    kw.setdefault("backend", a.backend)
    for tmpl, idx in groups.items():
        if all((name, i) in done for i in idx):
            continue
        planner = make_planner(compiled[idx[0]], "rmpc", **kw)
        fn = jit_episode(planner, a.steps, batched=True)
        params = stack_params([scene_params(compiled[i]) for i in idx])
        keys = jnp.stack([jax.random.fold_in(jax.random.PRNGKey(a.seed), 1000 * i) for i in idx])
        t0 = time.time()
        exe = fn.lower(params, keys).compile()
        t1 = time.time()
        log = jax.block_until_ready(exe(params, keys))
        wall, compile_s = time.time() - t1, t1 - t0
        with out.open("a") as f:
            for j, i in enumerate(idx):
                f.write(json.dumps({
                    "config": name, "settings": kw, "scene": i, "steps_T": a.steps,
                    "success": bool(log.success[j]), "final_distance": float(log.final_distance[j]),
                    "steps": int(log.steps[j]), "collision_events": int(log.collision_events[j]),
                    "collision_ratio": float(log.collision_ratio[j]), "nan_count": int(log.nan_count[j]),
                    "batch_wall_s": wall, "compile_s": compile_s, "batch_size": len(idx),
                }) + "\n")
        print(f"{name} template {len(idx)} scenes: compile {compile_s:.0f}s run {wall:.1f}s, success "
              f"{int(np.sum(log.success))}/{len(idx)}", flush=True)
