# issue 59, session 2, call C (the machine warm from call B, its /tmp/site and /tmp/wsite; carry
# .dev59/code .dev59/common.sh .dev59/callC.sh): the bench with --backend auto (Warp, resident) at K = 1024, 4096,
# H = 30, and MJX-JAX at K = 1024 once more beside it
set -x
[ -d /tmp/site/mujoco ] && [ -d /tmp/wsite/warp ] || { echo "fresh machine: nothing of calls A, B"; exit 2; }
. .dev59/common.sh
cd .dev59/code && export PYTHONPATH=/tmp/site:/tmp/wsite:$PWD && cat COMMIT  # the committed code (git archive HEAD)
timeout 250 python3 -m experiments.bench --backend auto --samples 1024 4096 --horizon 30 30 --out $OUT/bench_warp.json > $OUT/bench_warp.log 2>&1
echo "bench warp rc=$? at ${SECONDS}s"
grep -m1 picked_by $OUT/bench_warp.log
echo "$(grep -c 'linesearch iterations limit' $OUT/bench_warp.log) ls, $(grep -c 'solver iterations limit' $OUT/bench_warp.log) it, $(grep -ci 'overflow -' $OUT/bench_warp.log) overflow"
timeout $((330 - SECONDS)) python3 -m experiments.bench --samples 1024 --horizon 30 --out $OUT/bench_jax_again.json > $OUT/bench_jax_again.log 2>&1
echo "bench jax again rc=$? at ${SECONDS}s"
python3 -c "
import json
for f in ['bench_warp.json', 'bench_jax_again.json']:
    for r in json.load(open('$OUT/' + f)):
        print(f, r['backend'], r['K'], round(r['lookahead_s'], 4), round(r['plan_hz'], 2), round(r['lookahead_steps_per_s']))
"
