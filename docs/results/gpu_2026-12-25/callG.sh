# issue 59, call G (warm from F; carry .dev59/q2 .dev59/common.sh .dev59/same_episodes.py .dev59/callG.sh): Warp assembled
# in /tmp/wsite; tests/test_warp_lookahead.py on the GPU; the Warp side of the slice, --backend warp (--batch 1, the
# only batch it steps), seeds 0..47 as three processes of 16 beside call F's MJX-JAX run; all rows back as one tarball
set -x
[ -d /tmp/site/mujoco ] && [ -f /tmp/wp/part1 ] && [ -d /tmp/code ] || { echo "fresh machine: nothing of call F"; exit 2; }
. .dev59/common.sh
cp .dev59/same_episodes.py /tmp/same_episodes.py
cat /tmp/wp/part1 .dev59/q2/part2 | sha256sum
mkdir -p /tmp/wsite && cat /tmp/wp/part1 .dev59/q2/part2 | xz -d -T8 | tar -x -C /tmp/wsite || exit 3
cd /tmp/code && export PYTHONPATH=/tmp/site:/tmp/wsite:$PWD XLA_PYTHON_CLIENT_PREALLOCATE=false && cat COMMIT
tail -2 /tmp/r/mjx48.log | cut -c 1-200
for i in 0 1 2; do
  a=$((16 * i)); b=$((a + 16))
  setsid nohup bash -c "cd /tmp/code; SECONDS=0; python3 -m experiments.sim_eval --backend warp --methods rmpc --scene-seeds $a:$b --scenes 16 --out /tmp/r/warp$i > /tmp/r/warp$i.log 2>&1; echo \"rc=\$? in \${SECONDS}s\" > /tmp/r/warp$i.done" > /dev/null 2>&1 < /dev/null &
done
timeout 150 python3 -m pytest -n 0 -q -p no:cacheprovider tests/test_warp_lookahead.py > /tmp/r/tests_warp.log 2>&1; echo "tests rc=$? at ${SECONDS}s"; tail -c 600 /tmp/r/tests_warp.log
while [ $SECONDS -lt 540 ] && ! { [ -f /tmp/r/warp0.done ] && [ -f /tmp/r/warp1.done ] && [ -f /tmp/r/warp2.done ] && [ -f /tmp/r/mjx48.done ]; }; do sleep 10; done
echo "waited to ${SECONDS}s"; cat /tmp/r/*.done
for d in mjx48 warp0 warp1 warp2; do echo "$d: $(wc -l < /tmp/r/$d/episodes.jsonl 2>/dev/null) rows"; grep -a "ep/s" /tmp/r/$d.log | tail -1 | tr '\r' '\n' | tail -1 | cut -c 1-120; done
grep -ah "^rmpc " /tmp/r/*.log
cd /tmp/r && tar -czf $OUT/slice.tgz --exclude='*.png' mjx48 warp0 warp1 warp2 *.log *.done; ls -la $OUT
