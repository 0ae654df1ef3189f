# Issue 13: can state-entropy pre-training (PEBBLE's unsupervised phase, 15k of the 150k steps,
# the setting that lifted HalfCheetah's lowest seed in robustness5.yaml) bring Hopper's paper
# method (TRPO) to 0.9 at 350 labels? At 5 seeds (hopper-trpo5.yaml) 350 labels read 0.81 with
# two seeds that stand and never hop (0.49, 0.56): the failure pre-training's exploration aims
# at. The true-reward cells are hopper-trpo's (same name, steps and args): give the same --out.
#   rlhp archive benchmarks/results/hopper-trpo --to runs/hopper-trpo
#   rlhp sweep benchmarks/specs/hopper-trpo-pretrain.yaml --out runs/hopper-trpo --labels 350 --workers 2
#   rlhp report runs/hopper-trpo/Hopper-v5/true-trpo-s* runs/hopper-trpo/Hopper-v5/labels*-trpo-pretrain-s* --goal 0.9 --out docs/img/hopper-trpo-pretrain
name: hopper-trpo-pretrain
description: Hopper-v5, 150k steps, TRPO with 15k steps of state-entropy pre-training at 350 and 700 labels against TRPO on the true reward, 5 seeds
envs:
  Hopper-v5: {steps: 150000}
labels: [350, 700]   # both at 5 seeds (2026-12-21): IQM 0.68 / 0.57 against 0.81 / 0.93 without
seeds: 5
variants:
  - {name: true-trpo, args: {reward: true, algo: trpo}}
  - {name: trpo-pretrain, args: {algo: trpo, pretrain-steps: 15000}}
args: {sync: true, eval-every: 25000}
