# issue 59, call 4 (carry .dev59/p2; the machine warm from call 3, its /tmp/site and
# /tmp/wp/part1): Warp assembled in /tmp/wsite; the Warp look-ahead's bench with --levers at K = 1024, H = 30 (session 2, call 4),
# its tests, what --backend auto picks
set -x
. .dev59/common.sh
ls -la /tmp/wp || exit 2
cat /tmp/wp/part1 .dev59/p2/part2 | sha256sum
mkdir -p /tmp/wsite && cat /tmp/wp/part1 .dev59/p2/part2 | xz -d -T4 | tar -x -C /tmp/wsite || exit 3
export PYTHONPATH=/tmp/site:/tmp/wsite:$PWD
python3 -c "import warp as wp; wp.init(); print(wp.__version__, wp.get_cuda_device_count())" 2>&1 | tail -3
python3 -c "from rmpc_jax.c_lookahead import fastest_backend; print('auto:', fastest_backend())" 2>&1 | tail -1
timeout 260 python3 -m experiments.bench --backend warp --levers --samples 1024 --horizon 30 --out $OUT/bench_warp_levers.json > $OUT/bench_warp_levers.log 2>&1
tail -c 2500 $OUT/bench_warp_levers.log
timeout 150 python3 -m pytest -n 0 -q -p no:cacheprovider tests/test_warp_lookahead.py > $OUT/tests_warp.log 2>&1
tail -c 1500 $OUT/tests_warp.log
grep -c "overflow" $OUT/bench_warp_levers.log; grep "overflow -" $OUT/bench_warp_levers.log | sort | uniq -c
