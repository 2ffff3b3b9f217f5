# The on-line detour layout, RMPC at five settings x planner seeds 0-3 (from the repository root;
# OUT=folder for the runs). Each run is one sim_eval episode, ideal world, C look-ahead.
OUT=${OUT:-detour_variants}
for v in "base:" "dist2:--disturbance 2" "k32:--samples 32" "h36:--horizon 36" "k32d2:--samples 32 --disturbance 2"; do
  name=${v%%:*}; flags=${v#*:}
  for s in 0 1 2 3; do
    python -m experiments.sim_eval --scenes-file docs/results/rccar_detour_variants/scenes.json \
      --robot rccar --methods rmpc --seed $s $flags --out $OUT/${name}_s$s
  done
done
# The last two rows of README.md: with geo_progress.diff applied (git apply), the same loop
# with RMPC_GEO=0.02 in the environment and --allow-code-change, without and with --disturbance 2.
