#!/usr/bin/env bash
# The detour work's GPU-scale targets (docs/DETOUR.md): the named pick, td3_teacher, trained at
# the gpu preset and tested once on the test pairs, one seed per scene. Each stage is one run
# and its test under its own time limit and writes under OUT; a stage that fails or runs out
# of time leaves the others (a train stage's checkpoints stay in OUT/<stage>, `--resume`
# continues it; the sweep stage saves its cell at its end, a rerun skips a saved cell).
#   static    static_maze: train, then its 1,000 test pairs (summary.json)
#   heldout   procedural_maze on its 200 training mazes, tested on 1,000 pairs of the 50 held-out
#             mazes: one sweep cell (EVAL_SCENES=procedural_maze:test), so that training and the
#             held-out test share one process and fit one call; the fields give the sweep's cell
#             the gpu preset's sizing (OUT/heldout/cells/*.json)
#   default   the main job, `make train ENV=static_maze` at the gpu preset (irm_td3)
#   experiments/gpu_targets.sh OUT [STAGES]     STAGES: a subset of "static heldout default" (default all)
#   LIMIT_S (per stage, its test included, default 540), STEPS (default: the preset's), PYTHON (default python3),
#   ARGS (more words, e.g. "num_envs=16 hidden=32,32" for a CPU check of the commands; the last of a field wins)
set -u
out=${1:?OUT}
stages=${2:-"static heldout default"}
py=${PYTHON:-python3}
limit=${LIMIT_S:-540}
extra="${STEPS:+STEPS=$STEPS} ${ARGS:-}"  # the words every stage passes on, after its own (the last of a field wins)
mkdir -p "$out"
PYTHON="$py" bash experiments/machine.sh > "$out/machine.txt" 2>&1
# the map's distance table on procedural_maze as the held-out study's (experiments/study.sh heldout)
maze_table="privileged.resolution=0.5 privileged.table_mb=2048"
# the sweep cell at the gpu preset: the preset's value of each field the sweep's own GPU
# sizing sets (irm_nav/sweep/plan.py, GPU_SIZING), read from the preset
gpu_sizing=$("$py" -c "import functools
from irm_nav.sweep.plan import GPU_SIZING
from irm_nav.training.config import make_config
c = make_config('gpu', algo='td3_teacher')
print(' '.join(f'{k}={functools.reduce(getattr, k.split(\".\"), c)}' for k in GPU_SIZING))") || exit 1
for stage in $stages; do
  case $stage in
    static)
      # shellcheck disable=SC2086
      timeout "$limit" "$py" -m irm_nav.train PRESET=gpu ENV=static_maze ALGO=td3_teacher $extra OUT="$out" RUN=static CACHE=off \
        > "$out/static.log" 2>&1 || echo "# static ended with status $?" ;;
    heldout)
      # shellcheck disable=SC2086
      timeout "$limit" "$py" -m experiments.sweep --cells-only NAME=heldout METHODS=td3_teacher PAIR_WITH=td3_teacher SEEDS=1 \
        SCENES=procedural_maze REWARDS=dense EVAL_SCENES=procedural_maze:test TRACE=0 $maze_table $gpu_sizing $extra OUT="$out" CACHE=off \
        > "$out/heldout.log" 2>&1 || echo "# heldout ended with status $?" ;;
    default)
      # shellcheck disable=SC2086
      timeout "$limit" "$py" -m irm_nav.train PRESET=gpu ENV=static_maze $extra OUT="$out" RUN=default CACHE=off \
        > "$out/default.log" 2>&1 || echo "# default ended with status $?" ;;
    *) echo "stage must be static, heldout or default, got $stage" >&2; exit 2 ;;
  esac
done
tail -n 3 "$out"/*.log
