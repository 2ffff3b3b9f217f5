#!/bin/bash
# issue 55, the >= 120 obstacle / >= 40 clear development run, continued on the code with the one-plan
# policy fix (bitwise the same episodes, 1.2-1.5x faster): the folder begun on 220cea1 resumed with
# --allow-code-change, the rest new
cd /work/snap64b
S=/work/runs/s64
PY=/work/main/.venv/bin/python
run() { out=$1; shift; [ -f $out/summary.json ] && return; if [ -d $out ]; then nice -n 19 $PY -m experiments.sim_eval --resume $out --allow-code-change --workers 2 > $out.resume.log 2>&1 || echo "FAILED $out"; else nice -n 19 $PY -m experiments.sim_eval --robot rccar --world ideal --workers 2 --methods rmpc --push-plan --out $out "$@" > $out.log 2>&1 || echo "FAILED $out"; fi; }
for c in c d e; do
  run $S/obstacle_${c}_rmpc_soft --scene-seeds $S/obstacle_${c}_seeds.json --scenes 24
  run $S/obstacle_${c}_rmpc_k32 --scene-seeds $S/obstacle_${c}_seeds.json --scenes 24 --samples 32
  if [ $c = c ]; then
    run $S/clear_b_rmpc_soft --scene-seeds $S/clear_b_seeds.json --scenes 24
    run $S/clear_b_rmpc_k32 --scene-seeds $S/clear_b_seeds.json --scenes 24 --samples 32
  fi
done
echo ALLDONE
