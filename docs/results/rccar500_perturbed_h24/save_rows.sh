# Copy a running study's whole rows here, to be committed: episodes.jsonl.gz (whole lines
# only, gzip -n so that the same rows give the same bytes) and compare_so_far.md.
#   bash save_rows.sh RUN [PYTHON]    RUN: the run folder; PYTHON: a Python with rmpc_jax
set -e
RUN=${1:?the run folder}
HERE=$(cd "$(dirname "$0")" && pwd)
n=$(wc -l < "$RUN/episodes.jsonl")  # a line still being written has no newline yet
head -n "$n" "$RUN/episodes.jsonl" | gzip -n -9 > "$HERE/episodes.jsonl.gz"
cd "$HERE/../../.."  # the repository root: the table names the folder from there
"${2:-python}" -m experiments.compare docs/results/rccar500_perturbed_h24 2>/dev/null \
  > "$HERE/compare_so_far.md"
echo "$n rows"
