#!/usr/bin/env bash
# The study of docs/RESULTS.md under its protocol (docs/EVALUATION.md, "A study that decides"):
# every part one sweep command at the CPU scale (the cpu preset: 16 environments per seed, 64-64
# networks, one update of batch 128 per 4 env steps), whichever machine runs it.
#   experiments/study.sh PART [SEEDS]
#     choices (validation pairs only; the test pairs are never played):
#       pilot     td3 and irm_td3 (share 0.1), static_maze dense, both pair draws (episode, time):
#                 the per-seed SD of the paired difference and the correlation common draws buy
#       variants  irm_td3 at share 0.1: the paper's episodic bonus, the centred one, the
#                 non-episodic one with its own value head; trap_probe
#       a3c       A3C's learning rate x entropy coefficient, minibatches of 4 whole environments
#     figures (validation and test pairs; choices read the validation pairs, the figures the test):
#       e1        dose-response at equal shares: icm_td3 and irm_td3 at shares 0-0.3, static_maze sparse
#       dense     the primary family on static_maze, dense reward: td3, icm_td3, irm_td3; and Table 1's
#                 other arms (ddpg, a3c, sac, E3's arms: td3 and ddpg at policy delay 1 and 2 with the
#                 targets every 2 critic updates), the reference rows
#       sparse    the primary family on static_maze, sparse reward
#       trap      the primary family on the trap probe (sparse), the reference rows
#       reference the reference policies on every scene (and procedural_maze's held-out mazes)
#     past the paper (docs/DETOUR.md; validation pairs):
#       levers    a screen: td3 alone and with each detour lever (history 4, curriculum, privileged
#                 shaping, the planner as a teacher over the first half, the three training levers
#                 together), static_maze dense, equal env steps and gradient steps
#       memory    a second screen beside levers' td3 cell (its seeds and pair draws): td3 with the
#                 teacher and history 4, irm_td3 with and without history 4, td3 with the GRU core;
#                 `python -m experiments.analyze screen SWEEP=<OUT>/levers ARMS=... NAME=screen_memory`
#                 (docs/results/levers_memory.md)
#       confirm_memory  the memory screen's candidate (irm_td3 with history 4) on the test pairs
#                 beside the dense sweep's td3, irm_td3 and teacher cells
#       confirm   the screen's candidate (td3 with the teacher over the first half) on the test pairs
#                 beside the family's td3 and irm_td3 cells of dense and trap (the same cells:
#                 what one part saved the other skips); `python -m experiments.analyze confirm`
#       her       hindsight relabelling beside the bonus on the family's sparse sweep: td3 with one-step
#                 targets, alone and with agent.hindsight=16, next to the family's td3 and irm_td3
#                 (exploratory; `python -m experiments.analyze reread SWEEP=<OUT>/sparse`)
#       heldout   generalisation: td3, irm_td3 and the confirmed arm trained on procedural_maze's 200
#                 training mazes (dense) and tested on its 50 held-out ones, the teacher's goal cells
#                 0.5 m (its fields 1.5 GB); `python -m experiments.analyze reread
#                 SWEEP=<OUT>/heldout ON=procedural_maze:test`
#     SEEDS       seeds per cell (default: the part's, from docs/RESULTS.md's power analysis)
#   OUT=folder (default docs/data/results/study), BUDGET_S=s (start no program after s seconds; rerun the
#   same command to go on: saved cells are skipped), REPORT=1 (rewrite the outputs only), CELLS_ONLY=1
#   (save the cells, no outputs: a machine without rliable or matplotlib),
#   SHARE=s VARIANT="..." (the bonus chosen on validation, for e1, dense, sparse, trap), DRAWS=episode|time
#   (the pair draws chosen by the pilot, for every part after it); each defaults to the choice saved in
#   OUT/choices.json (python -m experiments.run_study writes it), else to share 0.1, no variant, episode.
set -eu
part=${1:?PART pilot|variants|a3c|e1|dense|sparse|trap|reference|levers|memory|confirm_memory|confirm|her|heldout}
out=${OUT:-docs/data/results/study}
py=${PYTHON:-python3}
extra=(); [ -n "${REPORT:-}" ] && extra=(--report); [ -n "${CELLS_ONLY:-}" ] && extra+=(--cells-only)
chosen() { if [ -f "$out/choices.json" ]; then "$py" -c "import json, sys; v = json.load(open(sys.argv[1])).get(sys.argv[2]); print('' if v is None else v)" "$out/choices.json" "$1"; fi; }
share=${SHARE:-$(chosen share)}; share=${share:-0.1}
variant=${VARIANT-$(chosen variant)}  # e.g. "intrinsic.centred=true"
draws=${DRAWS:-$(chosen draws)}; draws=${draws:-episode}  # the pair draws the pilot chose (episode or time)
seeds=$(chosen seeds); seeds=${seeds:-28}  # the pilot's seeds per cell for the parts that decide
common=(PRESET=cpu EPISODES=1000 eval.validation_episodes=1000 BUDGET_S=${BUDGET_S:-0} agent.expl_noise_decay_steps=200000 "${extra[@]}")
[ "$part" != pilot ] && common+=(pair_draws=$draws)
bonus="intrinsic.share=$share${variant:+;$variant}"
arms="td3,icm_td3:$bonus,irm_td3:$bonus"
teacher="privileged.teacher=1;privileged.teacher_steps=120000"  # the planner as a teacher over the first half of 240k env steps
sweep() { "$py" -m experiments.sweep OUT="$out" "${common[@]}" "$@"; }
case $part in
  pilot)
    for draws in episode time; do
      sweep NAME=pilot_$draws SETS=validation STEPS=240000 SEEDS=${2:-12} REWARDS=dense METHODS="td3,irm_td3:intrinsic.share=0.1" \
        pair_draws=$draws PAIR_WITH=td3 TRACE=0
    done ;;
  variants)
    v="irm_td3:intrinsic.share=0.1,irm_td3:intrinsic.share=0.1;intrinsic.centred=true"
    v="$v,irm_td3:intrinsic.share=0.1;intrinsic.episodic=false;intrinsic.value=separate"
    sweep NAME=variants SETS=validation STEPS=100000 SEEDS=${2:-10} SCENES=trap_probe REWARDS=sparse METHODS="td3,$v" PAIR_WITH=td3 TRACE=0 ;;
  a3c)
    sweep NAME=a3c_grid SETS=validation STEPS=240000 SEEDS=${2:-3} REWARDS=dense METHODS="a3c:agent.minibatches=4" \
      "agent.lr=0.0003|0.001|0.003" "agent.entropy_coef=0|0.01|0.03" PAIR_WITH=a3c TRACE=0 ;;
  e1)
    sweep NAME=e1 STEPS=150000 SEEDS=${2:-10} REWARDS=sparse METHODS="icm_td3${variant:+:$variant},irm_td3${variant:+:$variant}" \
      intrinsic.weight=0 "intrinsic.share=0|0.03|0.1|0.3" PAIR_WITH="irm_td3:intrinsic.share=0" TRACE=0 ;;
  dense)
    e3="td3:agent.policy_delay=1,ddpg:agent.target_every=2,ddpg:agent.policy_delay=2;agent.target_every=2"
    sweep NAME=dense STEPS=240000 SEEDS=${2:-$seeds} REWARDS=dense METHODS="$arms,ddpg,a3c,sac,$e3,planner,dwa,random" PAIR_WITH=td3 ;;
  sparse)
    sweep NAME=sparse STEPS=240000 SEEDS=${2:-$seeds} REWARDS=sparse METHODS="$arms" PAIR_WITH=td3 ;;
  trap)
    sweep NAME=trap STEPS=100000 SEEDS=${2:-$seeds} SCENES=trap_probe REWARDS=sparse METHODS="$arms,planner,dwa,random" PAIR_WITH=td3 ;;
  levers)
    l="td3,td3:agent.history=4,td3:curriculum.pool=256,td3:privileged.shaping=1,td3:$teacher,td3:$teacher;privileged.shaping=1;curriculum.pool=256"
    sweep NAME=levers SETS=validation STEPS=240000 SEEDS=${2:-3} REWARDS=dense METHODS="$l" PAIR_WITH=td3 TRACE=0 ;;
  memory)
    # the GRU arm last: it is the slowest on the CPU
    m="td3,td3:agent.history=4;$teacher,irm_td3:$bonus,irm_td3:$bonus;agent.history=4,td3:agent.recurrent=gru"
    sweep NAME=levers SETS=validation STEPS=240000 SEEDS=${2:-3} REWARDS=dense METHODS="$m" PAIR_WITH=td3 TRACE=0 ;;
  confirm_memory)
    # the memory screen's candidate, irm_td3 with history 4, beside the dense sweep's td3, irm_td3
    # and teacher cells (docs/results/levers_memory.md); `python -m experiments.analyze reread
    # SWEEP=<OUT>/dense PAIR_WITH="irm_td3:$bonus;agent.history=4" ARMS=... NAME=confirm_memory`
    sweep NAME=dense STEPS=240000 SEEDS=${2:-$seeds} REWARDS=dense METHODS="td3,irm_td3:$bonus,td3:$teacher,irm_td3:$bonus;agent.history=4" PAIR_WITH=td3 ;;
  confirm)
    t="privileged.teacher=1;privileged.teacher_steps"  # the teacher over the first half of each budget, as screened
    sweep NAME=dense STEPS=240000 SEEDS=${2:-$seeds} REWARDS=dense METHODS="td3,irm_td3:$bonus,td3:$t=120000" PAIR_WITH=td3
    sweep NAME=trap STEPS=100000 SEEDS=${2:-$seeds} SCENES=trap_probe REWARDS=sparse METHODS="td3,irm_td3:$bonus,td3:$t=50000" PAIR_WITH=td3 ;;
  her)
    sweep NAME=sparse STEPS=240000 SEEDS=${2:-$seeds} REWARDS=sparse METHODS="td3,irm_td3:$bonus,td3:agent.n_step=1,td3:agent.n_step=1;agent.hindsight=16" PAIR_WITH=td3 ;;
  heldout)
    t="$teacher;privileged.resolution=0.5;privileged.table_mb=2048"
    sweep NAME=heldout STEPS=240000 SEEDS=${2:-$seeds} SCENES=procedural_maze REWARDS=dense EVAL_SCENES=procedural_maze:test \
      METHODS="td3,irm_td3:$bonus,td3:$t" PAIR_WITH=td3 ;;
  reference)
    sweep NAME=reference METHODS=planner,dwa,random REWARDS=dense SEEDS=5 SCENES=static_maze,random_boxes,dynamic_obstacles,procedural_maze,trap_probe \
      EVAL_SCENES=procedural_maze:test ;;
  *) echo "PART must be pilot, variants, a3c, e1, dense, sparse, trap, reference, levers, memory, confirm_memory, confirm, her or heldout" >&2; exit 2 ;;
esac
