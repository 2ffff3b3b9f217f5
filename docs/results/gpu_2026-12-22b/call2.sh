# call 2 (carry .snap .wp2), on the machine warm from call 1 (its /tmp/site and /tmp/wp/part1): MJX-Warp at K = 1024, 4096, H = 30
set -x
. .snap/common.sh
ls -la /tmp/wp || exit 2
cat /tmp/wp/part1 .wp2/part2 | sha256sum   # 1895214d73a817158a9b9d5dde44bf6d732d946486e0a7ebf91cdf2710fa95b5
mkdir -p /tmp/wsite && cat /tmp/wp/part1 .wp2/part2 | xz -d | tar -x -C /tmp/wsite || exit 3
export PYTHONPATH=/tmp/site:/tmp/wsite:$PWD
python3 -c "import warp as wp; wp.init(); print(wp.__version__, wp.get_cuda_device_count())" 2>&1 | tail -3
timeout 400 python3 -m experiments.bench --impl warp --samples 1024 4096 --horizon 30 30 --out $OUT/bench_warp.json 2>&1 | tail -40 > $OUT/bench_warp.log
