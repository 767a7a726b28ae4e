#!/usr/bin/env bash
# The study of docs/RESULTS.md (experiments/run_study.py, its parts experiments/study.sh at the
# CPU scale) in GPU calls that each keep under the device's limit: a call copies the committed
# study's cells, unpacks over them the archive it is given (what earlier calls added), runs the study
# until LIMIT_S, and packs what it and the earlier calls added, not the committed cells, so the
# archive stays small (saved cells are skipped on the next call, so calls add up to the study).
#   experiments/gpu_study.sh OUT [ARCHIVE_IN] [LIMIT_S]
#   PARTS="variants e1" experiments/gpu_study.sh ...   study.sh's parts in that order instead (with
#   DRAWS, SHARE, VARIANT as study.sh takes them), for parts another machine does not run; they save
#   cells only (the GPU image lacks rliable): `study.sh PART` with REPORT=1 writes the outputs here
#   A call needs of docs/data only docs/data/results/study/choices.json (the choices the parts read):
#   the rest may stay behind where the working tree would be over the device's size limit
set -u
out=${1:?OUT}; archive=${2:-}; limit=${3:-480}
work=/tmp/gpu_study; rm -rf "$work"; mkdir -p "$work" "$out"  # what earlier calls added travels in the archive only
[ -d docs/data/results/study ] && mkdir -p "$work/study" && cp -r docs/data/results/study/. "$work/study/"  # the committed cells
touch "$work/.committed"; sleep 1  # files newer than this mark are what the calls added
[ -n "$archive" ] && [ -f "$archive" ] && tar xzf "$archive" -C "$work" --touch
PYTHON=python3 bash experiments/machine.sh > "$work/machine.txt" 2>&1
if [ -n "${PARTS:-}" ]; then
  end=$(( $(date +%s) + limit ))
  for part in $PARTS; do
    left=$(( end - $(date +%s) )); [ "$left" -le 10 ] && break
    OUT="$work/study" PYTHON=python3 CELLS_ONLY=1 timeout "$left" bash experiments/study.sh "$part" >> "$work/run_study.log" 2>&1
    echo "$part exit $?" >> "$work/run_study.log"
  done
else
  timeout "$limit" python3 -m experiments.run_study OUT="$work/study" MAX_SEEDS="${MAX_SEEDS:-32}" > "$work/run_study.log" 2>&1
  echo "run_study exit $?" >> "$work/run_study.log"
fi
(cd "$work" && find . -type f -newer .committed -print0 | tar czf "$out/study.tar.gz" --null -T -)
tail -20 "$work/run_study.log"
