# issue 59, call 1 (carry .dev59; fresh machine): the wheels into /tmp/site, Warp's part 1 kept in
# /tmp/wp; MJX-JAX and 16-thread C MuJoCo at K = 1024, 4096, H = 30
set -x
[ -f .dev59/whl/trimesh-5.2.5-py3-none-any.whl ] || exit 9
. .dev59/common.sh
mkdir -p /tmp/wp && cp .dev59/p1/part1 /tmp/wp/part1
nvidia-smi -L; nproc; git log -1 --format=%h 2>/dev/null
python3 -c "import jax, jaxlib, mujoco; from mujoco import mjx; print(jax.devices(), jax.__version__, jaxlib.__version__, mujoco.__version__)"
timeout 270 python3 -m experiments.bench --samples 1024 4096 --horizon 30 30 --out $OUT/bench_jax.json > $OUT/bench_jax.log 2>&1
timeout 210 python3 -m experiments.bench --backend c --samples 1024 4096 --horizon 30 30 --out $OUT/bench_c.json > $OUT/bench_c.log 2>&1
tail -c 1500 $OUT/bench_jax.log; tail -c 1500 $OUT/bench_c.log
ls -la /tmp/wp
