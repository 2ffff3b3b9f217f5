# issue 59, call H (warm from G): wait for the slice's unfinished runs (the Warp processes and MJX-JAX keep running
# in their own sessions), resume none; all rows back as one tarball
set -x
[ -d /tmp/r ] || { echo "fresh machine"; exit 2; }
while [ $SECONDS -lt 560 ] && ! { [ -f /tmp/r/warp0.done ] && [ -f /tmp/r/warp1.done ] && [ -f /tmp/r/warp2.done ] && [ -f /tmp/r/mjx48.done ]; }; do sleep 10; done
echo "waited to ${SECONDS}s"; cat /tmp/r/*.done
for d in mjx48 warp0 warp1 warp2; do echo "$d: $(wc -l < /tmp/r/$d/episodes.jsonl 2>/dev/null) rows"; done
grep -ah "^rmpc " /tmp/r/*.log
cd /tmp/r && tar -czf $OUT/slice.tgz --exclude='*.png' mjx48 warp0 warp1 warp2 *.log *.done; ls -la $OUT
