#!/usr/bin/env bash
# The study of docs/RESULTS.md at its CPU scale (experiments/study.sh cpu ...) in one GPU call:
# the same commands and settings, so a part measured here and one measured on the CPU follow
# one protocol. Parts run in order, each under its own time limit; results/study_cpu (cells
# already saved, e.g. by an earlier call) is copied in first and skipped by the sweep's resume.
#   COMMIT=<sha> experiments/gpu_study.sh OUT PART[:WEIGHT] ...     e.g. e1 table reference e2:3
set -u
out=${1:?OUT}; shift
mkdir -p "$out/study_cpu"
[ -d results/study_cpu ] && cp -r results/study_cpu/. "$out/study_cpu/"
{ echo "commit ${COMMIT:-unknown}"; nvidia-smi --query-gpu=name,memory.total --format=csv,noheader; python3 --version; } > "$out/machine.txt" 2>&1
for spec in "$@"; do
  part=${spec%%:*}; weight=""; [ "$spec" != "$part" ] && weight=${spec#*:}
  start=$(date +%s)
  OUT="$out/study_cpu" PYTHON=python3 timeout "${PART_LIMIT_S:-300}" experiments/study.sh cpu "$part" $weight > "$out/$part.log" 2>&1
  echo "$spec: exit $? after $(( $(date +%s) - start )) s" | tee -a "$out/parts.txt"
  tail -3 "$out/$part.log"
done
