# Issue 13: Hopper's labels to 0.9 at 200 and 350 labels with 5 seeds. At 3 seeds
# (hopper-trpo-budgets.yaml) the paper's method with TRPO reads 0.81 at 200 and 0.84 at 350 with
# intervals that overlap 700's 0.94, and one seed (1) decides both; hopper-trpo.yaml has the
# true-reward and 700-label cells at 5 seeds. Same cell names, steps and args as those specs:
# give all three the same --out and each cell runs once (seeds 3-4 at 200 and 350 are new).
#   rlhp archive benchmarks/results/hopper-trpo --to runs/hopper-trpo
#   rlhp sweep benchmarks/specs/hopper-trpo5.yaml --out runs/hopper-trpo --workers 2 --order seed
#   rlhp report runs/hopper-trpo/Hopper-v5/true-trpo-s* runs/hopper-trpo/Hopper-v5/labels*-trpo-s* --goal 0.9 --out docs/img/hopper-trpo5
name: hopper-trpo5
description: Hopper-v5, 150k steps, the paper's method with TRPO at 200-700 labels against TRPO on the true reward, 5 seeds
envs:
  Hopper-v5: {steps: 150000}
labels: [200, 350, 700]
seeds: 5
variants:
  - {name: true-trpo, args: {reward: true, algo: trpo}}
  - {name: trpo, args: {algo: trpo}}
args: {sync: true, eval-every: 25000}
