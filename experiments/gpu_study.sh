#!/usr/bin/env bash
# The study of docs/RESULTS.md (experiments/run_study.py, its parts experiments/study.sh at the
# CPU scale) in GPU calls that each keep under the device's limit: the study's folder travels as
# one archive, a call unpacks the archive it is given (else copies the committed study's cells), runs the study until LIMIT_S, and packs
# the folder again (saved cells are skipped on the next call, so calls add up to the study).
#   experiments/gpu_study.sh OUT [ARCHIVE_IN] [LIMIT_S]
#   PARTS="variants e1" experiments/gpu_study.sh ...   study.sh's parts in that order instead (with
#   DRAWS, SHARE, VARIANT as study.sh takes them), for parts another machine does not run
set -u
out=${1:?OUT}; archive=${2:-}; limit=${3:-480}
work=/tmp/gpu_study; mkdir -p "$work" "$out"
if [ -n "$archive" ] && [ -f "$archive" ]; then tar xzf "$archive" -C "$work"
elif [ -d docs/data/results/study ]; then mkdir -p "$work/study" && cp -r docs/data/results/study/. "$work/study/"; fi  # the committed cells
{ git rev-parse HEAD 2>/dev/null; nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
  python3 --version; python3 -c "import jax, mujoco; print('jax', jax.__version__, 'mujoco', mujoco.__version__)"; } > "$work/machine.txt" 2>&1
if [ -n "${PARTS:-}" ]; then
  end=$(( $(date +%s) + limit ))
  for part in $PARTS; do
    left=$(( end - $(date +%s) )); [ "$left" -le 10 ] && break
    OUT="$work/study" PYTHON=python3 timeout "$left" bash experiments/study.sh "$part" >> "$work/run_study.log" 2>&1
    echo "$part exit $?" >> "$work/run_study.log"
  done
else
  timeout "$limit" python3 -m experiments.run_study OUT="$work/study" MAX_SEEDS="${MAX_SEEDS:-32}" > "$work/run_study.log" 2>&1
  echo "run_study exit $?" >> "$work/run_study.log"
fi
tar czf "$out/study.tar.gz" -C "$work" .
tail -20 "$work/run_study.log"
