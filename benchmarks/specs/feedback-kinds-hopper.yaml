# What each kind of feedback buys for the same simulated human time on Hopper-v5, the task that
# needs hundreds of labels (rlhp.experiments.human_time: a pair 4 s, moments 2 s a clip, ratings
# 2 s a clip). The preset (TRPO), 150k steps, --sync, 3 seeds: the cells of hopper-trpo5.yaml
# (true reward; pairs at 350 and 700 labels, 1,400 s and 2,800 s of a person's time) with the
# same names, and at half of the 2,800 s that pairs need for 0.9 of the true reward: pairs,
# moments and ratings (12 s a query) at 117 queries, pairs and moments (8 s) at 175, ratings
# alone (4 s) at 350, and all four kinds (22 s) at 64.
#   rlhp archive benchmarks/results/hopper-trpo --to runs/hopper-kinds
#   rlhp sweep benchmarks/specs/feedback-kinds-hopper.yaml --out runs/hopper-kinds --workers 2 --order seed
#   rlhp report runs/hopper-kinds/Hopper-v5 --goal 0.9 --out docs/img/feedback-kinds-hopper
# Expected before it ran (notes/feedback-kinds.md): pairs alone 0.81 at 1,400 s and 0.93 at
# 2,800 s (5 seeds, docs/results.md). On HalfCheetah the mix of pairs, moments and ratings was
# the highest line at every time from 400 s on (1.23 against pairs' 1.06): if that holds here,
# the mix at 1,400 s lands near pairs at 2,800 s, about 0.9, which is the goal; pairs + moments
# (1.09 against 1.06 on HalfCheetah) near pairs at the same time, about 0.8.
# Added after the first five variants ran (pairs + moments 0.92, the three-kind mix 0.84):
# ratings alone and all four kinds. Expected: ratings alone below pairs at the same time (0.97
# against 1.09 on HalfCheetah); all four near the three-kind mix, its corrections a one-step
# lesson that teaches little about a gait (HalfCheetah: 1.03).
name: feedback-kinds-hopper
description: Hopper-v5 (TRPO), 150k steps, pairs at 1,400 s and 2,800 s of simulated human time against pairs + moments (+ ratings) at 1,400 s, 3 seeds
envs:
  Hopper-v5: {steps: 150000}
labels: [350]
seeds: 3
variants:
  - {name: true-trpo, args: {reward: true, algo: trpo}}
  - {name: trpo, labels: [350, 700], args: {algo: trpo}}
  - {name: trpo-mix, labels: [117], args: {algo: trpo, feedback: "pairs,moments,ratings"}}
  - {name: trpo-moments, labels: [175], args: {algo: trpo, feedback: "pairs,moments"}}
  - {name: trpo-ratings, labels: [350], args: {algo: trpo, feedback: ratings}}
  - {name: trpo-every-kind, labels: [64], args: {algo: trpo, feedback: "pairs,moments,ratings,corrections"}}
args: {sync: true, eval-every: 25000}
