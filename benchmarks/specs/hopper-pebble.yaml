# Issue 13: the PEBBLE variant that did best on HalfCheetah (SAC, 25-step clips, pebble-settings.yaml's
# pebble-seg25) on the second laptop task, Hopper, beside SAC on the true reward. Cut to fit one
# session of the 2-core machine: 100k steps (not the TRPO grid's 150k; SAC learns Hopper's
# hopping well inside 100k), one budget (200, the variant's best on HalfCheetah), 3 seeds.
# 6 cells of ~27 min on a free core.
#   rlhp sweep benchmarks/specs/hopper-pebble.yaml --out runs/hopper-pebble --workers 2 --order seed
#   rlhp report runs/hopper-pebble/Hopper-v5/true-sac-s* runs/hopper-pebble/Hopper-v5/labels*-pebble-seg25-s* --goal 0.9 --out docs/img/hopper-pebble
name: hopper-pebble
description: Hopper-v5, 100k steps, the PEBBLE variant (SAC, 25-step clips) at 200 labels against SAC on the true reward, 3 seeds
envs:
  Hopper-v5: {steps: 100000}
labels: [200]
seeds: 3
variants:
  - {name: true-sac, args: {reward: true, algo: sac}}
  - {name: pebble-seg25, args: {method: pebble, algo: sac, segment-steps: 25}}
args: {sync: true, eval-every: 25000}
