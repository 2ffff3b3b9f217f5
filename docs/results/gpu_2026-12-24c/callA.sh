# issue 59, session 2, call A (fresh machine; carry .dev59/whl .dev59/q1 .dev59/code .dev59/common.sh .dev59/callA.sh):
# the wheels into /tmp/site, Warp's part 1 kept in /tmp/wp; the bench's MJX-JAX and 16-thread C rows at
# K = 1024, 4096, H = 30; MJX-JAX's solver-setting rows (levers.py), its full-setting returns kept in
# /tmp/wp as the Warp rows' reference (call B)
set -x
[ -f .dev59/whl/trimesh-5.2.5-py3-none-any.whl ] || exit 9
. .dev59/common.sh
mkdir -p /tmp/wp && cp .dev59/q1/part1 /tmp/wp/part1
cd .dev59/code && export PYTHONPATH=/tmp/site:$PWD && cat COMMIT  # the committed code (git archive HEAD)
nvidia-smi -L; nproc
python3 -c "import jax, jaxlib, mujoco; from mujoco import mjx; print(jax.devices(), jax.__version__, jaxlib.__version__, mujoco.__version__)"
timeout 230 python3 -m experiments.bench --samples 1024 4096 --horizon 30 30 --out $OUT/bench_jax.json > $OUT/bench_jax.log 2>&1
echo "bench_jax rc=$? at ${SECONDS}s"
timeout 170 python3 -m experiments.bench --backend c --samples 1024 4096 --horizon 30 30 --out $OUT/bench_c.json > $OUT/bench_c.log 2>&1
echo "bench_c rc=$? at ${SECONDS}s"
left=$((575 - SECONDS))
timeout $left python3 docs/results/gpu_2026-12-24b/levers.py --backend mjx --samples 1024 --variants full,it_4_ls_4,tol_1e-4,tol_1e-4_it_3_ls_6 --budget-s $((left - 45)) --save-reference /tmp/wp/ref_mjx.json --out $OUT/levers_mjx.json > $OUT/levers_mjx.log 2>&1
echo "levers_mjx rc=$? at ${SECONDS}s"
cp /tmp/wp/ref_mjx.json $OUT/ref_mjx.json
grep -h '"lookahead_s"' $OUT/levers_mjx.log | cut -c 1-400
ls -la /tmp/wp
