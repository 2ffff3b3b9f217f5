# issue 59, session of 2026-12-25, call F (fresh machine; carry .dev59/whl .dev59/q1 .dev59/code .dev59/common.sh .dev59/callF.sh):
# wheels into /tmp/site, Warp's part 1 kept in /tmp/wp; the 48-scene development slice (pusher seeds 0..47, rmpc,
# the study default) with MJX-JAX, all 48 scenes in one batch, started in its own process session so it runs on
# while call G runs the Warp side of the same slice
set -x
[ -f .dev59/whl/trimesh-5.2.5-py3-none-any.whl ] || exit 9
. .dev59/common.sh
mkdir -p /tmp/wp /tmp/r && cp .dev59/q1/part1 /tmp/wp/part1
cp -r .dev59/code /tmp/code && cd /tmp/code && export PYTHONPATH=/tmp/site:$PWD && cat COMMIT
nvidia-smi -L; nproc
python3 -c "import jax, jaxlib, mujoco; from mujoco import mjx; print(jax.devices(), jax.__version__, jaxlib.__version__, mujoco.__version__)"
export XLA_PYTHON_CLIENT_PREALLOCATE=false
setsid nohup bash -c "cd /tmp/code; SECONDS=0; python3 -m experiments.sim_eval --backend mjx --batch 0 --methods rmpc --scene-seeds 0:48 --scenes 48 --out /tmp/r/mjx48 > /tmp/r/mjx48.log 2>&1; echo \"rc=\$? in \${SECONDS}s\" > /tmp/r/mjx48.done" > /dev/null 2>&1 < /dev/null &
sleep 15; tail -3 /tmp/r/mjx48.log; ls /tmp/r
