# Issue 13: does the PEBBLE variant's 350-label Hopper result (5 seeds, every one >= 1.16 of SAC's
# true-reward mean; hopper-pebble5.yaml) hold on two more seeds? Same cell name and args.
#   rlhp sweep benchmarks/specs/hopper-pebble-350x7.yaml --out runs/hopper-pebble-350x7 --workers 2
name: hopper-pebble-350x7
description: Hopper-v5, 100k steps, the PEBBLE variant (SAC, 25-step clips) at 350 labels, seeds 5-6
envs:
  Hopper-v5: {steps: 100000}
labels: [350]
seeds: [5, 6]
variants:
  - {name: pebble-seg25, args: {method: pebble, algo: sac, segment-steps: 25}}
args: {sync: true, eval-every: 25000}
