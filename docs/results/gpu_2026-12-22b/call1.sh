# 2026-12-22 session 2, call 1 (carry .whl .snap .wp1): MJX-JAX and 16-thread C MuJoCo at K = 1024, 4096, H = 30; Warp's part 1 kept in /tmp/wp
set -x
. .snap/common.sh
mkdir -p /tmp/wp && cp .wp1/part1 /tmp/wp/part1
nvidia-smi -L; nproc
python3 -c "import jax, jaxlib, mujoco; from mujoco import mjx; print(jax.devices(), jax.__version__, jaxlib.__version__, mujoco.__version__)"
timeout 250 python3 -m experiments.bench --samples 1024 4096 --horizon 30 30 --out $OUT/bench_jax.json 2>&1 | tail -40 > $OUT/bench_jax.log
timeout 200 python3 -m experiments.bench --backend c --samples 1024 4096 --horizon 30 30 --out $OUT/bench_c.json 2>&1 | tail -40 > $OUT/bench_c.log
ls -la /tmp/wp $OUT
