#!/bin/bash
# issue 55: the >= 120 obstacle / >= 40 clear development run, K = 16 (soft, today's) against K = 32, in chunks of 24
cd /work/snap64
run() { out=$1; shift; [ -f $out/summary.json ] && return; nice -n 19 /work/main/.venv/bin/python -m experiments.sim_eval --robot rccar --world ideal --workers 2 --methods rmpc --push-plan --out $out "$@" > $out.log 2>&1 || echo "FAILED $out"; }
S=/work/runs/s64
for c in c d e; do
  run $S/obstacle_${c}_rmpc_soft --scene-seeds $S/obstacle_${c}_seeds.json --scenes 24
  run $S/obstacle_${c}_rmpc_k32 --scene-seeds $S/obstacle_${c}_seeds.json --scenes 24 --samples 32
  if [ $c = c ]; then
    run $S/clear_b_rmpc_soft --scene-seeds $S/clear_b_seeds.json --scenes 24
    run $S/clear_b_rmpc_k32 --scene-seeds $S/clear_b_seeds.json --scenes 24 --samples 32
  fi
done
echo ALLDONE
