# call 2 (carry .snap .wp2), on the machine warm from call 1 (its /tmp/site and /tmp/wp/part1): MJX-Warp
set -x
. .snap/common.sh
ls -la /tmp/wp || exit 2
cat /tmp/wp/part1 .wp2/part2 | sha256sum
mkdir -p /tmp/wsite && cat /tmp/wp/part1 .wp2/part2 | xz -d | tar -x -C /tmp/wsite || exit 3
export PYTHONPATH=/tmp/site:/tmp/wsite:$PWD
python3 -c "import warp as wp; wp.init(); print(wp.__version__, wp.get_cuda_device_count())"
timeout 330 python3 -m experiments.bench --impl warp --samples 1024 4096 --horizon 30 30 --out $OUT/gpu_warp.json 2>&1 | tee $OUT/gpu_warp.log
