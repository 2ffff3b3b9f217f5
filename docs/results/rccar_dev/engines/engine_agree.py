"""Does the C look-ahead choose as the MJX look-ahead does? The car, development scenes.

    python docs/results/rccar_dev/engines/engine_agree.py SCENES.json OUT.jsonl [--every N]

Drives RMPC at the car's study settings (``make_planner(compiled, "rmpc", backend="c")``:
K = 16, H = 24, one draw, the escape) through each scene's episode in the ideal world
(the planning model stepped in MJX, :class:`rmpc_jax.loop.MjxWorld`, T = the scene's
``--steps auto`` budget, the episode ending at success), with ``sim_eval``'s planner key
of the scene. At every N-th control step it imagines the step's K weight vectors from
the same state twice, with the C look-ahead and with the MJX look-ahead
(:func:`rmpc_jax.rollout.lookahead`, as the planner's step does), and writes one line per
state: the K returns of each engine, the sample each chooses, and the planner's own
choice (which must be C's: a check of this script's copy of the step, asserted).

A state is *flat* where MJX's K returns span less than 1e-6 (every look-ahead sees the
same: nothing to choose by); on the others the question is whether C's choice is MJX's,
and, where not, how much MJX return it gives up (``regret``, m of discounted return, and
as a share of MJX's span of the K returns).
"""

import argparse
import json
import pathlib
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from rmpc_jax import rmp
from rmpc_jax.c_lookahead import physics_backend
from rmpc_jax.loop import MjxWorld, jit_planner
from rmpc_jax.loop.host import run_host_episode
from rmpc_jax.planners import METHODS, STUDY, make_planner, scene_params
from rmpc_jax.planners.base import controller, lookahead_model, rmp_policy, start_data, task
from rmpc_jax.planners.rmpc import ESCAPE_STAGE, sample_around
from rmpc_jax.rollout import DEFAULT_GAMMA, DEFAULT_SUBSTEPS, lookahead
from rmpc_jax.scene import Scene, compile_scene
from rmpc_jax.study.budget import auto_steps

STAGE, GATE = rmp.WEIGHT_NAMES.index("stage_distance"), rmp.WEIGHT_NAMES.index("line_gate")
ESCAPE_AFTER = 50  # the car's study setting (rmpc_jax/planners/defaults.py)


def returns_fn(planner, params0, mj_model, backend: str, horizon: int):
    """Jitted ``(params, obs, weights (K, W)) -> returns (K,)`` of one engine's look-ahead."""
    spec = planner.spec
    physics = physics_backend(backend, mj_model if backend == "c" else None, params0.lookahead_model()[0])
    ctrl = controller(spec)

    def f(p, obs, weights):
        traj = lookahead(lookahead_model(spec, p), start_data(p, obs), rmp_policy(spec, p.arrays), ctrl,
                         weights, task(spec, p.arrays), horizon, spec.lookahead_substeps, DEFAULT_GAMMA,
                         None, None, physics, None, 1.0, None)  # fmt: skip
        return traj.returns

    return jax.jit(f)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes")
    ap.add_argument("out")
    ap.add_argument("--every", type=int, default=8, help="compare every N-th control step")
    a = ap.parse_args(argv)
    if a.every < 1:
        raise ValueError(f"--every: must be >= 1, got {a.every}")
    scenes = [Scene.from_dict(s) for s in json.loads(pathlib.Path(a.scenes).read_text())]
    out = pathlib.Path(a.out)
    done = {json.loads(line)["scene"] for line in out.read_text().splitlines()} if out.exists() else set()
    cache = {}  # template -> (planner, jitted planner, C returns, MJX returns)
    mi = METHODS.index("rmpc")
    for i, scene in enumerate(scenes):
        if i in done:
            continue
        t0 = time.time()
        c = compile_scene(scene)
        params = scene_params(c)
        if c.template not in cache:
            planner = make_planner(c, "rmpc", backend="c")
            K, H = STUDY["rccar"].samples, STUDY["rccar"].horizon
            cache[c.template] = (planner, jit_planner(planner), K, H,
                                 returns_fn(planner, params, c.lookahead_mj_model, "c", H),
                                 returns_fn(planner, params, None, "mjx", H))  # fmt: skip
        planner, jitted, K, H, ret_c, ret_m = cache[c.template]
        rows = []

        def step_fn(state, obs):
            u, new = jitted.step(state, obs)
            t = len(rows_t)
            rows_t.append(t)
            if t % a.every:
                return u, new
            _, sub = jax.random.split(state.key)
            w = sample_around(sub, state.mean, K)
            escaping = bool(new.still >= ESCAPE_AFTER)
            if escaping:
                w = w.at[:, STAGE].set(jnp.float32(ESCAPE_STAGE)).at[:, GATE].set(0.0)
            rc, rm = np.asarray(ret_c(params, obs, w)), np.asarray(ret_m(params, obs, w))
            best = int(new.last_best)
            assert int(np.argmax(rc)) == best, (i, t, best, rc)
            span = float(rm.max() - rm.min())
            bm = int(np.argmax(rm))
            rows.append({
                "scene": i, "t": t, "escaping": escaping, "best_c": best, "best_m": bm,
                "flat": span < 1e-6, "span_m": span, "regret": float(rm[bm] - rm[best]),
                "returns_c": rc.tolist(), "returns_m": rm.tolist(),
            })  # fmt: skip
            return u, new

        rows_t = []
        T = auto_steps(scene)
        key = jax.random.fold_in(jax.random.PRNGKey(0), 1000 * i + mi)
        log = run_host_episode(planner, MjxWorld(params, DEFAULT_SUBSTEPS), T, key, params, step_fn=step_fn)
        for r in rows:
            r.update(success=bool(log.success), steps=int(log.steps))
        with out.open("a") as f:
            f.write("".join(json.dumps(r) + "\n" for r in rows))
        same = sum(r["best_c"] == r["best_m"] for r in rows if not r["flat"])
        live = sum(not r["flat"] for r in rows)
        print(f"scene {i}: success {bool(log.success)} at {int(log.steps)}, {len(rows)} states, "
              f"{live} not flat, same choice {same}, {time.time() - t0:.0f} s", file=sys.stderr, flush=True)


if __name__ == "__main__":
    main()
