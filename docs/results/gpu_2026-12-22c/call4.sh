# call 4 (a warm machine after call 3): the baselines never compared, mpc, open_loop and direct, twice with
# --deterministic and once with --no-deterministic, all three at once; only episodes and logs come back
set -x
. .snap/common.sh
export XLA_PYTHON_CLIENT_MEM_FRACTION=0.3
for RUN in d1 d2 nd; do
  DET=--deterministic; [ $RUN = nd ] && DET=--no-deterministic
  (timeout ${LIMIT:-400} python3 -m experiments.sim_eval $DET --methods open_loop,direct,mpc --out /tmp/b$RUN > /tmp/b$RUN.log 2>&1) &
done
wait
for RUN in d1 d2 nd; do tail -c 2000 /tmp/b$RUN.log > $OUT/b$RUN.log; cp /tmp/b$RUN/episodes.jsonl $OUT/ep_b$RUN.jsonl; done
