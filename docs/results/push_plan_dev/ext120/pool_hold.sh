#!/bin/bash
set -e
P=/work/main/docs/results/push_plan_dev
S=/work/runs/s65
PY=/work/main/.venv/bin/python
rm -rf $S/pool_soft $S/pool_h003
$PY $P/ext120/pool.py $S/pool_soft $P/obstacle48_rmpc_soft $P/ext120/obstacle_c_rmpc_soft $P/ext120/obstacle_d_rmpc_soft $P/ext120/obstacle_e_rmpc_soft $P/clear16_rmpc_soft $P/ext120/clear_b_rmpc_soft
$PY $P/ext120/pool.py $S/pool_h003 $P/obstacle48_rmpc_hold003 $S/obstacle_c_rmpc_hold003 $S/obstacle_d_rmpc_hold003 $S/obstacle_e_rmpc_hold003 $P/clear16_rmpc_hold003 $S/clear_b_rmpc_hold003
rm -rf $P/ext120/compare_160_hold003
$PY -m experiments.compare soft=$S/pool_soft h003=$S/pool_h003 --reference "rmpc[soft]" --strata --out $P/ext120/compare_160_hold003
