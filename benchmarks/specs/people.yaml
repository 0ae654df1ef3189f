# Issue 12's comparisons with simulated teachers, at the laptop ablations' scale (150k steps,
# 3 seeds, HalfCheetah's `true` and `full`-700 cells shared with laptop-ablations.yaml: give both
# specs the same --out):
# - ranking 4 clips against pairs at the same number of clips watched: pairs at 350 and 700
#   (700 and 1,400 clips), rankings of 4 at 50, 100, 175 and 350 (200 to 1,400 clips), beside
#   fewer-labels.yaml's pairs at 100 and 200 (200 and 400 clips);
# - three labellers, one of whom answers at random, each query answered by one of them in turn:
#   reliability-weighted (the default) against unweighted, beside one perfect labeller (`full`);
# - 10 demonstration episodes of a true-reward policy + 350 labels against 350 and 700 labels,
#   on HalfCheetah and Hopper, and the same demonstrations as preferences only (no cloning).
#   The demos are recorded from each env's `true-s0` cell first:
#     rlhp demos runs/ablations/HalfCheetah-v5/true-s0 --episodes 10 --out runs/demos/HalfCheetah-v5.npz
# Run with:
#   rlhp sweep benchmarks/specs/people.yaml --out runs/ablations --workers 2
#   python benchmarks/people.py runs/ablations        # the tables in docs/results.md
name: people
description: ranking 4 vs pairs, 3 labellers with one random, demos + labels; 150k steps, 3 seeds
envs:
  HalfCheetah-v5: {steps: 150000, args: {initial-labels: 25%}}   # the paper's, as when run (the preset has 50% since 2026-12-20)
  # PPO, as when these cells were run and reported: Hopper's preset trains with TRPO since
  # 2026-12-17 (hopper-trpo.yaml).
  Hopper-v5: {steps: 150000, args: {algo: ppo}}
labels: [350, 700]
seeds: 3
variants:
  - true
  - full
  - {name: rank-4, labels: [50, 100, 175, 350], envs: [HalfCheetah-v5], args: {clips-per-query: 4}}
  - name: crowd
    labels: [700]
    envs: [HalfCheetah-v5]
    args: {teacher: "crowd:oracle,oracle,random"}
  - name: crowd-unweighted
    labels: [700]
    envs: [HalfCheetah-v5]
    args: {teacher: "crowd:oracle,oracle,random", equal-labellers: true}
  - {name: demos, labels: [350], args: {demos: "runs/demos/{env}.npz"}}
  # The demonstrations as preferences only: no behaviour cloning.
  - {name: demos-no-bc, labels: [350], args: {demos: "runs/demos/{env}.npz", bc-epochs: 0}}
args: {sync: true, eval-every: 25000}
