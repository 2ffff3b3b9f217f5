# call 3 (carry .whl .snap, a fresh machine): the full quick default twice with --deterministic and once with
# --no-deterministic, all three at once (each 30 % of the GPU's memory); only episodes and logs come back
set -x
. .snap/common.sh
export XLA_PYTHON_CLIENT_MEM_FRACTION=0.3
for RUN in d1 d2 nd; do
  DET=--deterministic; [ $RUN = nd ] && DET=--no-deterministic
  (timeout ${LIMIT:-500} python3 -m experiments.sim_eval $DET --out /tmp/$RUN > /tmp/$RUN.log 2>&1) &
done
wait
for RUN in d1 d2 nd; do tail -c 2000 /tmp/$RUN.log > $OUT/$RUN.log; cp /tmp/$RUN/episodes.jsonl $OUT/ep_$RUN.jsonl; done
cp /tmp/d1/config.json $OUT/config_d1.json
