#!/usr/bin/env bash
# The intrinsic-motivation study of docs/RESULTS.md: every part as one sweep command.
#   experiments/study.sh SCALE PART [WEIGHT]
#     SCALE   cpu: the cpu preset (16 environments per seed, 64-64 networks, one update of batch 128 per
#                  4 env steps) for 250k env steps per seed (E1 and E3 150k, the probe 100k), on a 2-core CPU;
#             gpu: the sweep's GPU sizing (1,024 environments per seed, 12M steps), one H100/H200, in
#                  calls of at most 10 minutes (BUDGET_S: rerun the same command until it exits 0)
#     PART    e1: dose-response: sparse reward, static_maze, irm_td3 at five intrinsic weights, paired with weight 0
#             e2: hard exploration: trap_probe, sparse reward, td3 / icm_td3 / irm_td3 at WEIGHT, 10 seeds
#             table: Table 1 with the fair arms (td3 at policy_delay 1, ddpg at 2, a3c with one gradient step
#                    per environment's rollout) and the reference rows; E3 is its td3 / ddpg rows.
#                    cpu: dense reward; gpu: dense and sparse. Without WEIGHT, the cells without a bonus only.
#             e3: the update-count control alone, dense reward, at E1's budget, 5 seeds: td3 at
#                 policy_delay 1 (DDPG's actor updates) and 2, ddpg; gpu: ddpg at 2 as well
#             reference: the reference policies on every scene (and procedural_maze's held-out mazes)
#     WEIGHT  the intrinsic weight chosen from e1 (e2 and table)
#   STEPS=n sets the env steps per seed of e1, e2, e3 and table instead of the scale's
set -eu
budget=${BUDGET_S:-0}
extra=(); [ -n "${REPORT:-}" ] && extra=(--report)  # REPORT=1: rewrite the outputs from the saved cells
scale=${1:?SCALE cpu|gpu}; part=${2:?PART e1|e2|e3|table|reference}; weight=${3:-}
out=${OUT:-results/study_$scale}
py=${PYTHON:-python3}
case $scale in
  cpu) size=(PRESET=cpu BUDGET_S=$budget EPISODES=1000 learner.expl_noise_decay_steps=200000)
       steps=250000; e1_steps=150000; probe_steps=100000; rewards=dense; a3c="a3c:a3c.minibatches=16"
       e3_arms="ddpg,td3,td3:learner.policy_delay=1" ;;
  gpu) size=(PRESET=gpu BUDGET_S=${BUDGET_S:-480}); steps=12000000; e1_steps=12000000; probe_steps=6000000; rewards=dense,sparse
       a3c="a3c:a3c.minibatches=10"
       e3_arms="ddpg,ddpg:learner.policy_delay=2,td3,td3:learner.policy_delay=1" ;;
  *) echo "SCALE must be cpu or gpu" >&2; exit 2 ;;
esac
if [ -n "${STEPS:-}" ]; then steps=$STEPS; e1_steps=$STEPS; probe_steps=$STEPS; fi
bonus=""
[ -n "$weight" ] && bonus=",icm_td3:intrinsic.weight=$weight,irm_td3:intrinsic.weight=$weight"
case $part in
  e1) "$py" -m experiments.sweep "${extra[@]}" NAME=e1 OUT="$out" "${size[@]}" STEPS=$e1_steps METHODS=irm_td3 REWARDS=sparse SEEDS=5 \
        "intrinsic.weight=0|0.3|1|3|10" PAIR_WITH=irm_td3:intrinsic.weight=0 ;;
  e2) "$py" -m experiments.sweep "${extra[@]}" NAME=e2 OUT="$out" "${size[@]}" STEPS=$probe_steps SCENES=trap_probe REWARDS=sparse SEEDS=10 \
        METHODS="td3${bonus:?e2 needs WEIGHT},planner,dwa,random" PAIR_WITH=td3 ;;
  table) "$py" -m experiments.sweep "${extra[@]}" NAME=table1 OUT="$out" "${size[@]}" STEPS=$steps REWARDS=$rewards SEEDS=5 \
        METHODS="ddpg,ddpg:learner.policy_delay=2,$a3c,td3,td3:learner.policy_delay=1$bonus,planner,dwa,random" PAIR_WITH=td3 ;;
  e3) "$py" -m experiments.sweep "${extra[@]}" NAME=e3 OUT="$out" "${size[@]}" STEPS=$e1_steps REWARDS=dense SEEDS=5 \
        METHODS="$e3_arms" PAIR_WITH=td3 ;;
  reference) "$py" -m experiments.sweep "${extra[@]}" NAME=reference OUT="$out" "${size[@]}" METHODS=planner,dwa,random REWARDS=dense SEEDS=5 \
        SCENES=static_maze,random_boxes,dynamic_obstacles,procedural_maze EVAL_SCENES=procedural_maze:test ;;
  *) echo "PART must be e1, e2, e3, table or reference" >&2; exit 2 ;;
esac
