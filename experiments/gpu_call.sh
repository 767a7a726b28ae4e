#!/usr/bin/env bash
# One GPU call measuring what the docs report as "not measured on a GPU", in stages that
# each keep to a time limit and write under OUT (a stage that fails leaves the others):
#   lidar   the lidar alone at 16,384 environments: batched caster vs broadcast vs vmapped mjx.ray
#   ttr     time to TARGET held-out success, one seed each: the gpu preset, then the candidate
#           recipe (GPU_CANDIDATE), in the same call so that the two compare on one card
#   experiments/gpu_call.sh OUT [STAGES]        STAGES: a subset of "lidar ttr" (default both)
set -u
out=${1:?OUT}
stages=${2:-"lidar ttr"}
py=${PYTHON:-python3}
target=${TARGET:-0.9}
candidate=${GPU_CANDIDATE:-"hidden=256,256 agent.actor_lr=1e-3 agent.critic_lr=1e-3 intrinsic.lr=1e-3 agent.updates_per_step=4"}
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader > "$out/gpu.txt" 2>&1
for stage in $stages; do
  case $stage in
    lidar) timeout 150 "$py" -m experiments.bench OUT="$out/bench" SECTIONS=lidar DYNAMICS=planar REPEATS=5 || echo "# lidar stage ended with status $?" ;;
    ttr)
      timeout 220 "$py" -m experiments.time_to_result PRESET=gpu TARGET="$target" SEEDS=1 STEPS=40000000 OUT="$out/ttr_gpu" CACHE=off || echo "# ttr gpu ended with status $?"
      # shellcheck disable=SC2086
      timeout 220 "$py" -m experiments.time_to_result PRESET=gpu TARGET="$target" SEEDS=1 STEPS=40000000 OUT="$out/ttr_candidate" CACHE=off $candidate || echo "# ttr candidate ended with status $?" ;;
    *) echo "unknown stage $stage" >&2; exit 2 ;;
  esac
done
