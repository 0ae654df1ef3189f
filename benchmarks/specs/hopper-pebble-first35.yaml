# Issue 13: does the PEBBLE variant's 700-label Hopper line fall because its first fit has 70
# labels (10% of the budget) where the 350-label line's has 35? Same cells as hopper-pebble5.yaml
# at 700 labels, with the first fit held at 35 labels (`--initial-labels 35`); the other 665 come
# in rounds as before. Compare with labels700-pebble-seg25-s* and labels350-pebble-seg25-s* there.
# 35-36 min a cell, two side by side on the 2-core development machine (2026-12-21).
#   rlhp sweep benchmarks/specs/hopper-pebble-first35.yaml --out runs/hopper-pebble-first35 --workers 2
#   rlhp report runs/hopper-pebble/Hopper-v5/true-sac-s* runs/hopper-pebble-first35/Hopper-v5/labels700-* --goal 0.9 --out /tmp/first35
name: hopper-pebble-first35
description: Hopper-v5, 100k steps, the PEBBLE variant (SAC, 25-step clips) at 700 labels with 35 of them in the first fit, 5 seeds
envs:
  Hopper-v5: {steps: 100000}
labels: [700]
seeds: 5
variants:
  - {name: pebble-seg25-first35, args: {method: pebble, algo: sac, segment-steps: 25, initial-labels: 35}}
args: {sync: true, eval-every: 25000}
