# issue 59, call I (warm from H): tests/test_warp_lookahead.py on the GPU beside the MJX-JAX side of the slice (still
# running in its own session), then wait for it; all rows back as one tarball
[ -d /tmp/r ] || { echo "fresh machine"; exit 2; }
. .dev59/common.sh
cd /tmp/code && export PYTHONPATH=/tmp/site:/tmp/wsite:$PWD XLA_PYTHON_CLIENT_PREALLOCATE=false
timeout 280 python3 -m pytest -n 0 -q -p no:cacheprovider tests/test_warp_lookahead.py > /tmp/r/tests_warp.log 2>&1; echo "tests rc=$? at ${SECONDS}s"; tail -c 400 /tmp/r/tests_warp.log
while [ $SECONDS -lt 455 ] && ! [ -f /tmp/r/mjx48.done ]; do sleep 5; done
echo "waited to ${SECONDS}s"; cat /tmp/r/*.done; echo "mjx48: $(wc -l < /tmp/r/mjx48/episodes.jsonl) rows"
grep -ah "^rmpc " /tmp/r/mjx48.log
cd /tmp/r && tar -czf $OUT/slice.tgz --exclude='*.png' mjx48 warp0 warp1 warp2 *.log *.done; ls -la $OUT
