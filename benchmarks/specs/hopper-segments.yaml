# Issue 13's robustness goal on Hopper: is its shortfall a matter of credit within a clip?
# Hopper's preset clips are 60 steps (0.48 s; the paper's 1.5 s would be 187, capped at 60).
# With SAC on HalfCheetah, halving PEBBLE's 50-step segments lifted r̂'s per-step agreement with
# the reward and the return (pebble-settings.yaml). Here the paper's method with 30-step clips,
# 700 labels, the 5 seeds of robustness5.yaml, whose `true` and `full` cells it shares.
#   rlhp sweep benchmarks/specs/hopper-segments.yaml --out runs/ablations --workers 2
#   rlhp report runs/ablations/Hopper-v5 --goal 0.9 --out docs/img/hopper-segments
name: hopper-segments
description: Hopper-v5, 150k steps, 700 labels, 60-step clips (the preset) against 30, 5 seeds
envs:
  # PPO, as when these cells were run and reported: Hopper's preset trains with TRPO since
  # 2026-12-17 (hopper-trpo.yaml).
  Hopper-v5: {steps: 150000, args: {algo: ppo}}
labels: [700]
seeds: 5
variants:
  - true
  - full
  - {name: seg30, args: {segment-steps: 30}}
args: {sync: true, eval-every: 25000}
