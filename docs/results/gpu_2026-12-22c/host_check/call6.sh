# call 6 (a fresh machine): does the device host's CPU give the car study's perturbed RMPC episodes
# bit for bit? The code of a965e8f (the study's), C look-aheads, 6 workers (one per template), under a limit.
set -x
. .snap/common.sh
mkdir -p /tmp/w && tar -xf .snap/a965e8f.tar -C /tmp/w || exit 1
cd /tmp/w
export PYTHONPATH=/tmp/site:/tmp/w JAX_PLATFORMS=cpu
nproc; python3 -c "import jax, mujoco; print(jax.__version__, mujoco.__version__)"; date -u
timeout ${LIMIT:-330} python3 -m experiments.sim_eval --robot rccar --world perturbed --scenes 500 --methods rmpc --workers 6 --out /tmp/v > /tmp/v.log 2>&1
date -u; sleep 3
cp /tmp/v/episodes.jsonl /tmp/v/config.json $OUT/; tail -c 3000 /tmp/v.log > $OUT/v.log
for f in /tmp/v/worker*.log; do tail -c 2000 $f > $OUT/$(basename $f); done
