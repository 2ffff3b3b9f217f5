#!/bin/bash
# Pilot of the push plan on 24 development obstacle scenes of the car, ideal world.
cd /work/main
N=${N:-24}
for m in ${METHODS:-rmp}; do
  for pp in no-push-plan push-plan; do
    out=/work/runs/pilot_${m}_${pp}_$N
    [ -f $out/summary.json ] && continue
    .venv/bin/python -m experiments.sim_eval --robot rccar --scene-seeds /work/runs/car_dev.json --scenes $N \
      --methods $m --$pp --world ideal --workers 2 --out $out > $out.log 2>&1 || echo "FAILED $out"
  done
done
