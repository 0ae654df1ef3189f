# The paper's ablations where they can separate (its §3.3): a task that is not solved early
# (Hopper-v5, TRPO as its preset), few labels (200), 5 seeds: the full method against the offline
# reward model (no online queries), regression on the true return (target), segments of one step,
# random queries and no ensemble, beside the true-reward baseline. Every evaluation also writes
# r̂'s correlation with the true reward on the states the policy then visits
# (evaluations.csv `reward_true_correlation`). 150k steps, as the label-budget grid on this task
# (hopper-trpo-budgets.yaml, whose true-reward cells this grid shares): ~10-16 min a learned cell,
# two at a time on 2 cores; the full method and the offline one first:
#   rlhp sweep benchmarks/specs/ablations-separate.yaml --out runs/ablations-separate --workers 2 --order seed --only trpo,trpo-no-online-queries
#   rlhp sweep benchmarks/specs/ablations-separate.yaml --out runs/ablations-separate --workers 2 --order seed
#   rlhp report runs/ablations-separate --out docs/img/ablations-separate
# The expected ordering is written down before the grid runs (notes/ablations.md).
name: ablations-separate
description: Hopper-v5 (TRPO), 150k steps, 200 labels, the paper's ablations that it reports costing most, 5 seeds
envs:
  Hopper-v5: {steps: 150000}
labels: [200]
seeds: 5
variants:
  - {name: true-trpo, args: {reward: true, algo: trpo}}
  - {name: trpo, args: {algo: trpo}}
  - {name: trpo-no-online-queries, args: {algo: trpo, ablation: no-online-queries}}
  - {name: trpo-target, args: {algo: trpo, ablation: target}}
  - {name: trpo-segment-length-1, args: {algo: trpo, ablation: segment-length-1}}
  - {name: trpo-random-queries, args: {algo: trpo, ablation: random-queries}}
  - {name: trpo-no-ensemble, args: {algo: trpo, ablation: no-ensemble}}
args: {sync: true, eval-every: 25000}
