# Issue 13: the PEBBLE variant that did best on HalfCheetah (SAC, 25-step clips, pebble-settings.yaml's
# pebble-seg25) on the second laptop task, Hopper, beside SAC on the true reward. Cut to fit one
# session of the 2-core machine: 100k steps (not the TRPO grid's 150k), 200 labels (the
# variant's best on HalfCheetah) at 3 seeds first; 350 and 700 are the rest of the curve
# (`--labels 350` to run a part). A cell takes ~25 min on a free core, 45-80 on a shared one.
#   rlhp sweep benchmarks/specs/hopper-pebble.yaml --out runs/hopper-pebble --workers 2 --order seed
#   rlhp report runs/hopper-pebble/Hopper-v5/true-sac-s* runs/hopper-pebble/Hopper-v5/labels*-pebble-seg25-s* --goal 0.9 --out docs/img/hopper-pebble
name: hopper-pebble
description: Hopper-v5, 100k steps, the PEBBLE variant (SAC, 25-step clips) at 200-700 labels against SAC on the true reward, 3 seeds
envs:
  Hopper-v5: {steps: 100000}
labels: [200, 350, 700]   # all three at 3 seeds (2026-12-21)
seeds: 3
variants:
  - {name: true-sac, args: {reward: true, algo: sac}}
  - {name: pebble-seg25, args: {method: pebble, algo: sac, segment-steps: 25}}
args: {sync: true, eval-every: 25000}
