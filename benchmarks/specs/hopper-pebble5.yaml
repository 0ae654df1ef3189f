# Issue 13: the PEBBLE variant on Hopper at 5 seeds. At 3 seeds (hopper-pebble.yaml) it reads
# IQM 0.94 / 1.27 / 0.75 at 200 / 350 / 700 labels, and one collapsed seed at 700 decides the
# labels-to-0.9 rule. Same cell names, steps and args as that spec: give both the same --out and
# each cell runs once (seeds 3-4 are new). ~25 min a cell on a free core, 45-80 on a shared one.
#   rlhp archive benchmarks/results/hopper-pebble --to runs/hopper-pebble
#   rlhp sweep benchmarks/specs/hopper-pebble5.yaml --out runs/hopper-pebble --workers 2 --labels 350,700
#   rlhp report runs/hopper-pebble/Hopper-v5/true-sac-s* runs/hopper-pebble/Hopper-v5/labels*-pebble-seg25-s* --goal 0.9 --out docs/img/hopper-pebble5
name: hopper-pebble5
description: Hopper-v5, 100k steps, the PEBBLE variant (SAC, 25-step clips) at 200-700 labels against SAC on the true reward, 5 seeds
envs:
  Hopper-v5: {steps: 100000}
labels: [200, 350, 700]
seeds: 5
variants:
  - {name: true-sac, args: {reward: true, algo: sac}}
  - {name: pebble-seg25, args: {method: pebble, algo: sac, segment-steps: 25}}
args: {sync: true, eval-every: 25000}
