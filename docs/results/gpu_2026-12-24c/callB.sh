# issue 59, session 2, call B (the machine warm from call A, its /tmp/site and /tmp/wp; carry .dev59/q2
# .dev59/code .dev59/common.sh .dev59/callB.sh): Warp assembled in /tmp/wsite; the Warp look-ahead's solver-setting
# rows at K = 1024 (levers.py, beside MJX-JAX's returns of call A), tests/test_warp_lookahead.py, rows at K = 4096
set -x
[ -d /tmp/site/mujoco ] && [ -f /tmp/wp/part1 ] || { echo "fresh machine: nothing of call A"; exit 2; }
. .dev59/common.sh
cat /tmp/wp/part1 .dev59/q2/part2 | sha256sum
mkdir -p /tmp/wsite && cat /tmp/wp/part1 .dev59/q2/part2 | xz -d -T8 | tar -x -C /tmp/wsite || exit 3
cd .dev59/code && export PYTHONPATH=/tmp/site:/tmp/wsite:$PWD && cat COMMIT  # the committed code (git archive HEAD)
python3 -c "import warp as wp; wp.init(); print(wp.__version__, wp.get_cuda_device_count())" 2>&1 | tail -3
python3 -c "from rmpc_jax.c_lookahead import fastest_backend; print('auto:', fastest_backend())" 2>&1 | tail -1
REF=; [ -f /tmp/wp/ref_mjx.json ] && REF="--reference /tmp/wp/ref_mjx.json"
L=docs/results/gpu_2026-12-24b/levers.py
timeout 320 python3 $L --backend warp --samples 1024 --budget-s 260 --plan-hz full,quiet,it_4_ls_4,tol_1e-4_it_3_ls_6 $REF --out $OUT/levers_warp_1024.json > $OUT/levers_warp_1024.log 2>&1
echo "levers 1024 rc=$? at ${SECONDS}s"
timeout 140 python3 -m pytest -n 0 -q -p no:cacheprovider tests/test_warp_lookahead.py > $OUT/tests_warp.log 2>&1
echo "tests rc=$? at ${SECONDS}s"; tail -c 1200 $OUT/tests_warp.log
left=$((580 - SECONDS))
[ $left -gt 60 ] && timeout $left python3 $L --backend warp --samples 4096 --variants full,quiet,it_4_ls_4,ls_4,tol_1e-4_it_3_ls_6 --budget-s $((left - 40)) --out $OUT/levers_warp_4096.json > $OUT/levers_warp_4096.log 2>&1
echo "levers 4096 rc=$? at ${SECONDS}s"
for f in $OUT/levers_warp_*.log; do echo "$f: $(grep -c 'linesearch iterations limit' $f) ls, $(grep -c 'solver iterations limit' $f) it, $(grep -ci 'overflow -' $f) overflow"; done
grep -h '"lookahead_s"' $OUT/levers_warp_*.log | python3 -c "import sys, json; [print(r['variant'], r['K'], round(r['lookahead_s'], 4), round(r.get('plan_hz', 0), 2), r['push']['max_return_diff'], r['push']['spearman']) for r in map(json.loads, sys.stdin)]"
