# call 5 (a warm machine after call 4): rmp and mpc twice with --deterministic, both at once; episodes and logs come back
set -x
. .snap/common.sh
export XLA_PYTHON_CLIENT_MEM_FRACTION=0.45
for RUN in d1 d2; do
  (timeout ${LIMIT:-400} python3 -m experiments.sim_eval --deterministic --methods rmp,mpc --out /tmp/c$RUN > /tmp/c$RUN.log 2>&1) &
done
wait
for RUN in d1 d2; do tail -c 2000 /tmp/c$RUN.log > $OUT/c$RUN.log; cp /tmp/c$RUN/episodes.jsonl $OUT/ep_c$RUN.jsonl; done
