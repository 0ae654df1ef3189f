# Issue 13: one more seed of the PEBBLE variant on Hopper at both budgets, paired (after seeds 0-7
# at 700 labels and 0-7 at 350: hopper-pebble5.yaml, hopper-pebble-700x8.yaml,
# hopper-pebble-350x8.yaml). Same cell names and args as those specs.
#   rlhp sweep benchmarks/specs/hopper-pebble-s8.yaml --out runs/hopper-pebble-s8 --workers 2
name: hopper-pebble-s8
description: Hopper-v5, 100k steps, the PEBBLE variant (SAC, 25-step clips) at 350 and 700 labels, seed 8
envs:
  Hopper-v5: {steps: 100000}
labels: [350, 700]
seeds: [8]
variants:
  - {name: pebble-seg25, args: {method: pebble, algo: sac, segment-steps: 25}}
args: {sync: true, eval-every: 25000}
