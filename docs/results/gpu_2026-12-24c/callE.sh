# issue 59, call E (warm): sim_eval's quick default, rmpc only, with --backend mjx (beside call D's warp run)
[ -d /tmp/site/mujoco ] || { echo "fresh machine"; exit 2; }
. .dev59/common.sh
cd .dev59/code && export PYTHONPATH=/tmp/site:/tmp/wsite:$PWD && cat COMMIT
timeout 300 python3 -m experiments.sim_eval --backend mjx --methods rmpc --out $OUT/quick_mjx_rmpc > $OUT/quick_mjx_rmpc.log 2>&1; echo "mjx rc=$? at ${SECONDS}s"
tail -5 $OUT/quick_mjx_rmpc.log | grep -v "ep/s"
