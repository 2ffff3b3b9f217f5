# For the next GPU session (issue #37, item 3): one full quick default per call, ~8 min on an
# H100. Carry .whl .snap (this file as .snap/next_reruns.sh, common.sh beside it); run it three
# times on one warm machine: RUN=d1 then RUN=d2 with DET=--deterministic, RUN=nd with
# DET=--no-deterministic. Only episodes.jsonl and a log come back (the return takes few files).
set -x
. .snap/common.sh
timeout 560 python3 -m experiments.sim_eval ${DET:---deterministic} --out /tmp/$RUN 2>&1 | tail -5 > $OUT/$RUN.log
cp /tmp/$RUN/episodes.jsonl $OUT/ep_$RUN.jsonl
