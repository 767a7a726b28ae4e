#!/usr/bin/env bash
# The detour work's GPU-scale targets (docs/DETOUR.md): the named pick, td3_teacher, trained at
# the gpu preset and tested once on the test pairs, one seed per scene. Each stage is one train
# run (plus its test) under its own time limit and writes under OUT; a stage that fails or runs
# out of time leaves the others (its checkpoints stay in OUT/<stage>, `--resume` continues it).
#   static    static_maze: train, then its 1,000 test pairs (summary.json)
#   heldout   procedural_maze on its 200 training mazes, then 1,000 pairs of the 50 held-out
#             mazes (experiments.evaluate SCENE=procedural_maze:test)
#   default   the main job, `make train ENV=static_maze` at the gpu preset (irm_td3)
#   experiments/gpu_targets.sh OUT [STAGES]     STAGES: a subset of "static heldout default" (default all)
#   LIMIT_S (per stage, its test included, default 540), STEPS (default: the preset's), PYTHON (default python3),
#   ARGS (more train words, e.g. "num_envs=16 hidden=32,32" for a CPU check of the commands)
set -u
out=${1:?OUT}
stages=${2:-"static heldout default"}
py=${PYTHON:-python3}
limit=${LIMIT_S:-540}
extra="${STEPS:+STEPS=$STEPS} ${ARGS:-}"  # the words every stage passes to train
mkdir -p "$out"
PYTHON="$py" bash experiments/machine.sh > "$out/machine.txt" 2>&1
# the map's distance table on procedural_maze as the held-out study's (experiments/study.sh heldout)
maze_table="privileged.resolution=0.5 privileged.table_mb=2048"
for stage in $stages; do
  case $stage in
    static)
      # shellcheck disable=SC2086
      timeout "$limit" "$py" -m irm_nav.train PRESET=gpu ENV=static_maze ALGO=td3_teacher $extra OUT="$out" RUN=static CACHE=off \
        > "$out/static.log" 2>&1 || echo "# static ended with status $?" ;;
    heldout)
      # shellcheck disable=SC2086
      timeout $((limit - 240)) "$py" -m irm_nav.train PRESET=gpu ENV=procedural_maze ALGO=td3_teacher $maze_table $extra OUT="$out" RUN=heldout CACHE=off \
        > "$out/heldout.log" 2>&1 || echo "# heldout training ended with status $?"
      [ -f "$out/heldout/summary.json" ] && { timeout 240 "$py" -m experiments.evaluate RUN="$out/heldout" SCENE=procedural_maze:test \
        OUT="$out/heldout/eval_procedural_maze_test.json" >> "$out/heldout.log" 2>&1 || echo "# heldout test ended with status $?"; } ;;
    default)
      # shellcheck disable=SC2086
      timeout "$limit" "$py" -m irm_nav.train PRESET=gpu ENV=static_maze $extra OUT="$out" RUN=default CACHE=off \
        > "$out/default.log" 2>&1 || echo "# default ended with status $?" ;;
    *) echo "stage must be static, heldout or default, got $stage" >&2; exit 2 ;;
  esac
done
tail -n 3 "$out"/*.log
