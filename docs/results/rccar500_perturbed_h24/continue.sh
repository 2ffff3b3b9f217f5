# Go on with this study, every method in order: RMPC, rmp, direct and mpc from a clean
# worktree of a965e8f (the study's code), then open_loop from a clean worktree of d9d3d93 or
# later, which does not perceive for a planner that never reads its observation (the same
# episodes, 6-8x faster; README.md), resumed with --allow-code-change (kept in code_history).
#   RUN    the run folder (made as in README.md)
#   STUDY  the root of the a965e8f worktree; PYTHON a Python with its dependencies
#   BLIND  the root of the later worktree; BLIND_PYTHON its Python
# Each resume skips the finished (scene, method) pairs; one with nothing left only summarizes.
# A process started with setsid is its own autogroup, where `nice` does nothing: the line
# below lowers the autogroup instead (docs/benchmarks.md, caveats).
RUN=${RUN:?set RUN to the run folder}
STUDY=${STUDY:?set STUDY to the a965e8f worktree}
BLIND=${BLIND:?set BLIND to the d9d3d93 or later worktree}
echo 19 > /proc/self/autogroup 2>/dev/null
cd "$STUDY" || exit 1
for m in rmpc rmp direct mpc; do
  echo "== $(date -u +%FT%T) --methods $m"
  ${PYTHON:-python} -m experiments.sim_eval --resume "$RUN" --methods "$m" --workers 2 < /dev/null || exit $?
done
cd "$BLIND" || exit 1
echo "== $(date -u +%FT%T) --methods open_loop"
${BLIND_PYTHON:-python} -m experiments.sim_eval --resume "$RUN" --methods open_loop --workers 2 \
  --allow-code-change < /dev/null
