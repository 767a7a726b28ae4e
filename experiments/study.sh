#!/usr/bin/env bash
# The intrinsic-motivation study of docs/RESULTS.md: every part as one sweep command.
#   experiments/study.sh SCALE PART [WEIGHT]
#     SCALE   cpu: 16 environments per seed, 64-64 networks, 0.3-0.5 M env steps per seed, 2-core CPU;
#             gpu: the sweep's GPU sizing (1,024 environments per seed, 12 M steps), one H100/H200,
#                  in calls of at most 10 minutes (BUDGET_S: rerun the same command until it exits 0)
#     PART    e1: dose-response, sparse reward, static_maze, irm_td3 at five intrinsic weights, paired with weight 0
#             e2: hard exploration, trap_probe, sparse reward, td3 / icm_td3 / irm_td3 at WEIGHT, 10 seeds
#             table: Table 1 with the fair arms (td3 at policy_delay 1, ddpg at 2, a3c with one gradient step
#                    per environment's rollout) and the reference rows, dense and sparse; E3 reads its dense setting
#             reference: the reference policies on every scene (and procedural_maze's held-out mazes)
#     WEIGHT  the intrinsic weight chosen from e1 (e2 and table)
set -eu
scale=${1:?SCALE cpu|gpu}; part=${2:?PART e1|e2|table|reference}; weight=${3:-0.3}
out=${OUT:-results/study_$scale}
py=${PYTHON:-python3}
case $scale in
  cpu) size=(PRESET=cpu NUM_ENVS=16 batch_size=128 updates_per_step=4 hidden=64,64 intrinsic_hidden=64,64 learning_starts=10000
             expl_noise_decay_steps=300000 iterations_per_call=500 EPISODES=1000)
       steps=500000; probe_steps=300000; a3c="a3c:a3c_minibatches=16" ;;
  gpu) size=(PRESET=gpu BUDGET_S=${BUDGET_S:-480}); steps=12000000; probe_steps=6000000; a3c="a3c:a3c_minibatches=10" ;;
  *) echo "SCALE must be cpu or gpu" >&2; exit 2 ;;
esac
case $part in
  e1) "$py" -m experiments.sweep NAME=e1 OUT="$out" "${size[@]}" STEPS=$steps METHODS=irm_td3 REWARDS=sparse SEEDS=5 \
        "intrinsic_weight=0|0.3|1|3|10" PAIR_WITH=irm_td3:intrinsic_weight=0 ;;
  e2) "$py" -m experiments.sweep NAME=e2 OUT="$out" "${size[@]}" STEPS=$probe_steps SCENES=trap_probe REWARDS=sparse SEEDS=10 \
        METHODS=td3,icm_td3,irm_td3,planner,dwa,random intrinsic_weight=$weight PAIR_WITH=td3 ;;
  table) "$py" -m experiments.sweep NAME=table1 OUT="$out" "${size[@]}" STEPS=$steps REWARDS=dense,sparse SEEDS=5 \
        METHODS="ddpg,ddpg:policy_delay=2,$a3c,td3,td3:policy_delay=1,icm_td3,irm_td3,planner,dwa,random" intrinsic_weight=$weight PAIR_WITH=td3 ;;
  reference) "$py" -m experiments.sweep NAME=reference OUT="$out" "${size[@]}" METHODS=planner,dwa,random REWARDS=dense SEEDS=5 \
        SCENES=static_maze,random_boxes,dynamic_obstacles,procedural_maze EVAL_SCENES=procedural_maze:test ;;
  *) echo "PART must be e1, e2, table or reference" >&2; exit 2 ;;
esac
