# issue 59, call 2 (carry .dev59 with part 2 only; the machine warm from call 1, its /tmp/site and
# /tmp/wp/part1): Warp assembled in /tmp/wsite; the Warp look-ahead's bench at K = 1024, 4096, H = 30,
# its tests, what --backend auto picks; MJX-JAX at K = 1024 again beside it
set -x
. .dev59/common.sh
ls -la /tmp/wp || exit 2
cat /tmp/wp/part1 .dev59/p2/part2 | sha256sum
mkdir -p /tmp/wsite && cat /tmp/wp/part1 .dev59/p2/part2 | xz -d -T4 | tar -x -C /tmp/wsite || exit 3
export PYTHONPATH=/tmp/site:/tmp/wsite:$PWD
python3 -c "import warp as wp; wp.init(); print(wp.__version__, wp.get_cuda_device_count())" 2>&1 | tail -3
python3 -c "from rmpc_jax.c_lookahead import fastest_backend; print('auto:', fastest_backend())" 2>&1 | tail -1
timeout 290 python3 -m experiments.bench --backend warp --samples 1024 4096 --horizon 30 30 --out $OUT/bench_warp.json > $OUT/bench_warp.log 2>&1
tail -c 2500 $OUT/bench_warp.log
timeout 150 python3 -m pytest -n 0 -q -p no:cacheprovider tests/test_warp_lookahead.py > $OUT/tests_warp.log 2>&1
tail -c 1500 $OUT/tests_warp.log
timeout 100 python3 -m experiments.bench --samples 1024 --horizon 30 --out $OUT/bench_jax_again.json > $OUT/bench_jax_again.log 2>&1
tail -c 600 $OUT/bench_jax_again.log
