#!/bin/bash
cd /work/main
run() { out=$1; shift; [ -f $out/summary.json ] && return; .venv/bin/python -m experiments.sim_eval --robot rccar --world ideal --workers 2 --methods rmpc --out $out "$@" > $out.log 2>&1 || echo "FAILED $out"; }
run /work/runs/pilot_rmpc_plan2_24 --scene-seeds /work/runs/car_dev.json --scenes 24 --push-plan
run /work/runs/clear_rmpc_base_16 --scene-seeds /work/runs/car_dev_clear.json --scenes 16 --no-push-plan
run /work/runs/clear_rmpc_plan2_16 --scene-seeds /work/runs/car_dev_clear.json --scenes 16 --push-plan
