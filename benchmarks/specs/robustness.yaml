# Issue 13's robustness question: does PEBBLE's unsupervised pre-training (a state-entropy reward
# for the first 15,000 steps, the first labels then from that policy's clips) rescue the seed that
# fails (HalfCheetah seed 1 scores 0.69 with 700 labels, and its true-reward run ends at 957.6)?
# The `true` and `full` cells are those of laptop-ablations.yaml (same steps and args): give both
# specs the same --out and they run once.
#   rlhp sweep benchmarks/specs/robustness.yaml --out runs/ablations --workers 2
#   rlhp report runs/ablations/HalfCheetah-v5 --out docs/img/robustness
name: robustness
description: HalfCheetah-v5, 150k steps, 700 labels, with and without 15k steps of state-entropy pre-training
envs:
  HalfCheetah-v5: {steps: 150000, args: {initial-labels: 25%}}   # the paper's, as when run (the preset has 50% since 2026-12-20)
labels: [700]
seeds: 3
variants:
  - true
  - full
  - {name: pretrain, args: {pretrain-steps: 15000}}
args: {sync: true, eval-every: 25000}
