#!/usr/bin/env bash
# The benchmark behind docs/PERFORMANCE.md, on one GPU: `python -m experiments.bench` in
# pieces that add to one OUT/bench.json, each under a time limit (compiles at 65,536
# environments can take minutes; a piece that runs out keeps the rows it finished).
#   experiments/bench_gpu.sh [OUT] [PIECES]     PIECES: a subset of the names below
#   BENCH_ARGS="REPEATS=3" experiments/bench_gpu.sh ...   adds options to every piece
set -u
out=${1:-bench_gpu}
pieces=${2:-"planar batch train memory beams mujoco obstacles wheeled batch65k"}
piece() {
  local limit=$1; shift
  timeout "$limit" "${PYTHON:-python3}" -m experiments.bench OUT="$out" "$@" ${BENCH_ARGS:-} || echo "# piece '$*' ended with status $?"
}
for p in $pieces; do
  case $p in
    planar) piece 300 SECTIONS=physics,lidar,env DYNAMICS=planar ;;
    wheeled) piece 200 SECTIONS=physics,env DYNAMICS=wheeled STEPS=10 ;;
    batch) piece 200 SECTIONS=batch BATCHES=1024,4096 ;;  # 16384: the planar piece
    beams) piece 120 SECTIONS=beams ;;
    mujoco) piece 60 SECTIONS=mujoco ;;
    batch65k) piece 200 SECTIONS=batch BATCHES=65536 ;;
    obstacles) piece 200 SECTIONS=obstacles ;;
    train) piece 420 SECTIONS=train ;;
    memory) piece 420 SECTIONS=memory ;;  # td3 memoryless, with a history of 4, recurrent
    *) echo "unknown piece $p" >&2; exit 2 ;;
  esac
done
