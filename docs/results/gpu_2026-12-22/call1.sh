# 2026-12-22 call 1 (carry .whl .snap): MJX-JAX and 16-thread C MuJoCo at K = 1024, 4096, H = 30; the quick default with --deterministic
set -x
. .snap/common.sh
nvidia-smi -L; nproc
python3 -c "import jax, jaxlib, mujoco; from mujoco import mjx; print(jax.devices(), jax.__version__, jaxlib.__version__, mujoco.__version__)"
timeout 230 python3 -m experiments.bench --samples 1024 4096 --horizon 30 30 --out $OUT/bench_jax.json 2>&1 | tail -40 > $OUT/bench_jax.log
timeout 170 python3 -m experiments.bench --backend c --samples 1024 4096 --horizon 30 30 --out $OUT/bench_c.json 2>&1 | tail -40 > $OUT/bench_c.log
timeout 170 python3 -m experiments.sim_eval --deterministic --out $OUT/d1 2>&1 | tail -40 > $OUT/d1.log
ls -la $OUT
