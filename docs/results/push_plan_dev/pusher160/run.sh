#!/bin/bash
cd /work/snap66
for pp in no-push-plan push-plan; do
  out=/work/runs/s66/pusher160_rmpc_$pp
  /work/main/.venv/bin/python -m experiments.sim_eval --robot pusher --world ideal --methods rmpc --workers 2 --$pp \
    --scene-seeds /work/runs/s66/pusher_dev160.json --scenes 160 --out $out > $out.log 2>&1 || echo FAILED $out
done
echo ALLDONE
