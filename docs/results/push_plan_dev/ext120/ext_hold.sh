#!/bin/bash
# issue 55: hold 0.003 on the rest of the 120 obstacle + 40 clear development set (chunks c, d, e, clear b)
cd /work/snap_hold
S=/work/runs/s65
E=/work/main/docs/results/push_plan_dev/ext120
PY=/work/main/.venv/bin/python
run() { out=$1; shift; [ -f $out/summary.json ] && return; if [ -d $out ]; then nice -n 5 $PY -m experiments.sim_eval --resume $out --workers 2 > $out.resume.log 2>&1 || echo "FAILED $out"; else nice -n 5 $PY -m experiments.sim_eval --robot rccar --world ideal --workers 2 --methods rmpc --push-plan --hold 0.003 --out $out "$@" > $out.log 2>&1 || echo "FAILED $out"; fi; }
for c in c d e; do
  run $S/obstacle_${c}_rmpc_hold003 --scene-seeds $E/obstacle_${c}_seeds.json --scenes 24
  if [ $c = c ]; then run $S/clear_b_rmpc_hold003 --scene-seeds $E/clear_b_seeds.json --scenes 24; fi
done
echo ALLDONE
