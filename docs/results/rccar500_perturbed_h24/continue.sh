# Go on with this study, every method in order (RMPC, then rmp, open_loop + direct, mpc).
# Run it from the root of a clean worktree of a965e8f; RUN is the run folder (made as in
# README.md); PYTHON a Python with the package's dependencies (default: python).
# Each resume skips the finished (scene, method) pairs; one with nothing left only summarizes.
# A process started with setsid is its own autogroup, where `nice` does nothing: the line
# below lowers the autogroup instead (docs/benchmarks.md, caveats).
RUN=${RUN:?set RUN to the run folder}
echo 19 > /proc/self/autogroup 2>/dev/null
for m in rmpc rmp open_loop,direct mpc; do
  echo "== $(date -u +%FT%T) --methods $m"
  ${PYTHON:-python} -m experiments.sim_eval --resume "$RUN" --methods "$m" --workers 2 < /dev/null || exit $?
done
