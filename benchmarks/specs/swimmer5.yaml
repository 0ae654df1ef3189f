# Issue 13's robustness goal (no seed below 0.6 of the task's true-reward mean, IQM >= 0.9 at 5
# seeds) on the laptop grid's third task. laptop.yaml's Swimmer cells (300k steps, 3 seeds) found
# the fast gait on 2 of 3 seeds with 700 labels (0.67 +- 0.41); robustness5.yaml covered
# HalfCheetah and Hopper only. Here Swimmer at 5 seeds with the paper's method (PPO, the preset).
#   rlhp sweep benchmarks/specs/swimmer5.yaml --out runs/swimmer5 --workers 2 --order seed
#   rlhp report runs/swimmer5 --goal 0.9 --out docs/img/swimmer5
# Measured on the 2-core machine, one to three cells at a time (2026-12-17): 3-8 min a
# true-reward cell, 7-14 min a learned one. The TRPO variants ran on seeds 0 and 2 only
# (--only true-trpo,trpo --seeds 0,2); they did not rescue seed 2 (swimmer-rescue.yaml did).
name: swimmer5
description: Swimmer-v5, 300k steps, the paper's method at 700 labels, with and without pre-training, against the true reward, 5 seeds
envs:
  Swimmer-v5: {steps: 300000, args: {initial-labels: 25%}}   # the paper's, as when run (the preset has 50% since 2026-12-18)
labels: [700]
seeds: 5
variants:
  - true
  - full
  - {name: pretrain, args: {pretrain-steps: 15000}}   # robustness5.yaml's best HalfCheetah variant
  # The paper's own algorithm with the zoo's Swimmer values (gamma 0.9999), as hopper-trpo.yaml
  # found on Hopper; each scored against TRPO on the true reward.
  - {name: true-trpo, args: {reward: true, algo: trpo}}
  - {name: trpo, args: {algo: trpo}}
args: {sync: true, eval-every: 25000}
