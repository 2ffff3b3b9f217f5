# issue 59, call D (warm from A-C): sim_eval's quick default with --backend warp and mjx in one call, a warp rerun (deterministic)
set -x
[ -d /tmp/site/mujoco ] && [ -d /tmp/wsite/warp ] || { echo "fresh machine: nothing of calls A, B"; exit 2; }
. .dev59/common.sh
cp .dev59/same_episodes.py /tmp/same_episodes.py
cd .dev59/code && export PYTHONPATH=/tmp/site:/tmp/wsite:$PWD && cat COMMIT
timeout 240 python3 -m experiments.sim_eval --backend warp --out $OUT/quick_warp > $OUT/quick_warp.log 2>&1; echo "warp rc=$? at ${SECONDS}s"
timeout 230 python3 -m experiments.sim_eval --backend mjx --out $OUT/quick_mjx > $OUT/quick_mjx.log 2>&1; echo "mjx rc=$? at ${SECONDS}s"
left=$((600 - 25 - SECONDS))
[ $left -gt 60 ] && timeout $left python3 -m experiments.sim_eval --backend warp --methods rmpc --out $OUT/quick_warp_rerun > $OUT/quick_warp_rerun.log 2>&1; echo "rerun rc=$? at ${SECONDS}s"
for d in quick_warp quick_mjx quick_warp_rerun; do tail -12 $OUT/$d.log | grep -v "it/s\|ep/s" ; done
python3 /tmp/same_episodes.py $OUT/quick_warp/episodes.jsonl $OUT/quick_mjx/episodes.jsonl 2>&1 | tail -5
python3 /tmp/same_episodes.py $OUT/quick_warp/episodes.jsonl $OUT/quick_warp_rerun/episodes.jsonl 2>&1 | tail -5
