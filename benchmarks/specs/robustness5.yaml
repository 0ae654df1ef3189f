# Issue 13's robustness goal at laptop scale: every seed of 5 at >= 0.6 of its task's
# true-reward mean and IQM >= 0.9 per task, for the paper's method (700 labels) and for its best
# labels-only variant here, PEBBLE's unsupervised pre-training (15,000 steps of state entropy
# before the first labels; robustness.yaml). Seeds 0-2 of `true` and `full` (and HalfCheetah's
# `pretrain`) are the cells of laptop-ablations.yaml and robustness.yaml: with the same --out
# they are not run again. New: 4 cells per variant on HalfCheetah, 2 + 2 + 5 on Hopper.
#   rlhp sweep benchmarks/specs/robustness5.yaml --out runs/ablations --workers 2
#   rlhp report runs/ablations --goal 0.9 --out docs/img/robustness5
name: robustness5
description: HalfCheetah-v5 and Hopper-v5, 150k steps, 700 labels with and without pre-training, 5 seeds
envs:
  HalfCheetah-v5: {steps: 150000, args: {initial-labels: 25%}}   # the paper's, as when run (the preset has 50% since 2026-12-20)
  # PPO, as when these cells were run and reported: Hopper's preset trains with TRPO since
  # 2026-12-17 (hopper-trpo.yaml).
  Hopper-v5: {steps: 150000, args: {algo: ppo}}
labels: [700]
seeds: 5
variants:
  - true
  - {name: pretrain, args: {pretrain-steps: 15000}}
  - full
args: {sync: true, eval-every: 25000}
