#!/bin/bash
cd /work/main
run() { out=$1; shift; [ -f $out/summary.json ] && return; .venv/bin/python -m experiments.sim_eval --robot rccar --world ideal --workers 2 --methods rmpc --out $out "$@" > $out.log 2>&1 || echo "FAILED $out"; }
python3 -c "
import json;s=json.load(open('/work/runs/car_dev.json'));json.dump(s[24:48],open('/work/runs/car_dev_obst_b.json','w'))"
run /work/runs/clear_rmpc_base_16 --scene-seeds /work/runs/car_dev_clear.json --scenes 16 --no-push-plan
run /work/runs/clear_rmpc_plan_16 --scene-seeds /work/runs/car_dev_clear.json --scenes 16 --push-plan
run /work/runs/obstb_rmpc_base_24 --scene-seeds /work/runs/car_dev_obst_b.json --scenes 24 --no-push-plan
run /work/runs/obstb_rmpc_plan_24 --scene-seeds /work/runs/car_dev_obst_b.json --scenes 24 --push-plan
