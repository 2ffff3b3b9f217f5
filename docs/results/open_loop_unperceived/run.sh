set -e
cd /work/study_h24 && /work/study_h24/.venv/bin/python -m experiments.sim_eval --robot rccar --world perturbed --scenes 2 --methods open_loop --out /work/runs/blind_check/old < /dev/null
cd /work/main && /work/main/.venv/bin/python -m experiments.sim_eval --robot rccar --world perturbed --scenes 2 --methods open_loop --out /work/runs/blind_check/new < /dev/null
