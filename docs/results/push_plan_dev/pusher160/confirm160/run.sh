#!/bin/bash
cd /work/snap67
for pp in push-plan no-push-plan; do
  out=/work/runs/s67/conf160_rmpc_$pp
  /work/main/.venv/bin/python -m experiments.sim_eval --robot pusher --world ideal --methods rmpc --workers 2 --$pp \
    --scene-seeds /work/runs/s67/conf160.json --scenes 160 --out $out > $out.log 2>&1 || echo FAILED $out
done
echo ALLDONE
