# The study's last steps, once every method has its 500 episodes in the run folder:
# the rows, the summary and figures of every method, the paired comparison with the goals'
# tests (compare/), and how each method's episodes end (analyze.txt).
#   bash finish.sh RUN [PYTHON]    RUN: the run folder; PYTHON: a Python with rmpc_jax
# Refuses (exit 1, nothing written) while a method has fewer than 500 whole rows or the run
# folder's summary is older than its last row (resume it once more: a resume with nothing
# left only summarizes).
set -e
RUN=${1:?the run folder}
PY=${2:-python}
HERE=$(cd "$(dirname "$0")" && pwd)
counts=$("$PY" - "$RUN/episodes.jsonl" <<'EOF'
import collections, json, sys
n = collections.Counter()
with open(sys.argv[1]) as f:
    for line in f:
        if line.endswith("\n"):
            n[json.loads(line)["method"]] += 1
print(" ".join(f"{m}={n[m]}" for m in ("rmpc", "rmp", "direct", "mpc", "open_loop")))
EOF
)
echo "rows: $counts"
for kv in $counts; do
  [ "${kv#*=}" -eq 500 ] || { echo "finish.sh: ${kv%=*} has ${kv#*=} of 500 rows" >&2; exit 1; }
done
[ "$RUN/summary.json" -nt "$RUN/episodes.jsonl" ] || {
  echo "finish.sh: $RUN/summary.json is older than its rows: resume once more" >&2; exit 1; }
bash "$HERE/save_rows.sh" "$RUN" "$PY"
cp "$RUN"/summary.json "$RUN"/summary.csv "$RUN"/success_by_steps.* "$RUN"/recall_collision*.png \
  "$RUN"/trajectories.png "$HERE/"
cd "$HERE/../../.."  # the repository root: the tables name the folder from there
"$PY" -m experiments.compare docs/results/rccar500_perturbed_h24 \
  --out docs/results/rccar500_perturbed_h24/compare 2>/dev/null
"$PY" docs/results/rccar500_ideal/analyze.py docs/results/rccar500_perturbed_h24 2>/dev/null \
  > docs/results/rccar500_perturbed_h24/analyze.txt
echo "written: compare/, analyze.txt, the summary and figures of all five methods"
