"""sim_eval with field constants patched (a development experiment; never for held-out scenes).

usage: python tune_sim_eval.py NAME=VALUE[,NAME=VALUE...] SIM_EVAL_ARGS...
"""
import math
import sys

import rmpc_jax.rmp.car as car_mod
import rmpc_jax.rmp.tuning as tuning_mod

for kv in filter(None, sys.argv[1].split(",")):
    k, v = kv.split("=")
    assert hasattr(tuning_mod, k), k
    value = eval(v, {"math": math})
    for mod in (tuning_mod, car_mod):
        if hasattr(mod, k):
            setattr(mod, k, float(value))
    print(f"tune: {k} = {float(value)!r}", file=sys.stderr)
from experiments.sim_eval import main  # noqa: E402

main(sys.argv[2:])
