#!/bin/bash
while ! grep -q ALLDONE /work/runs/s66/pusher_pp.out; do sleep 10; done
cd /work/snap66
for pp in no-push-plan push-plan; do
  out=/work/runs/s66/pusher160_rmp_$pp
  /work/main/.venv/bin/python -m experiments.sim_eval --robot pusher --world ideal --methods rmp --workers 2 --$pp \
    --scene-seeds /work/runs/s66/pusher_dev160.json --scenes 160 --out $out > $out.log 2>&1 || echo FAILED $out
done
echo RMPDONE
