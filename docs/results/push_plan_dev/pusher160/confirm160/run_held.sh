#!/bin/bash
cd /work/snap67p
out=/work/runs/s67/conf160_rmpc_plan_held
/work/main/.venv/bin/python -m experiments.sim_eval --robot pusher --world ideal --methods rmpc --workers 2 --push-plan \
  --scene-seeds /work/runs/s67/conf160.json --scenes 160 --out $out > $out.log 2>&1 || echo FAILED
echo DONE
