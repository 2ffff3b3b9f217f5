# call 1 (carry .whl .snap .jets .wp1): HEAD against the closed-form jets (a revert of 3573a2e), MJX-JAX, K=1024 H=30
set -x
. .snap/common.sh
mkdir -p /tmp/wp && cp .wp1/part1 /tmp/wp/part1
nvidia-smi -L; nproc
python3 -c "import jax, jaxlib, mujoco; from mujoco import mjx; print(jax.devices(), jax.__version__, jaxlib.__version__, mujoco.__version__)"
timeout 200 python3 -m experiments.bench --samples 1024 --horizon 30 --out $OUT/gpu_head.json 2>&1 | tee $OUT/gpu_head.log
(cd .jets && PYTHONPATH=/tmp/site:.. timeout 200 python3 -c "import rmpc_jax,sys; print(rmpc_jax.__file__); sys.argv=['bench','--samples','1024','--horizon','30','--out','$OUT/gpu_jets.json']; import runpy; runpy.run_module('experiments.bench', run_name='__main__')" 2>&1 | tee $OUT/gpu_jets.log)
timeout 120 python3 -m experiments.bench --samples 1024 --horizon 30 --out $OUT/gpu_head2.json 2>&1 | tee $OUT/gpu_head2.log
ls -la /tmp/wp
