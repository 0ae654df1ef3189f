# Demonstrations that show the task: Hopper-v5 with the preset (TRPO), whose true-reward runs
# hop (2,040 ± 495 at 150k steps, 3 seeds). The demonstrator is a 300k-step TRPO run on the true
# reward; its 10 episodes are checked against its own final evaluation (--max-gap 0.1):
#   rlhp train --env Hopper-v5 --reward true --algo trpo --steps 300000 --seed 0 --sync --run-dir runs/demos-src/Hopper-v5
#   rlhp demos runs/demos-src/Hopper-v5 --episodes 10 --max-gap 0.1 --out runs/demos/Hopper-v5.npz
#   rlhp sweep benchmarks/specs/demos-hopper.yaml --out runs/hopper-kinds --workers 2 --order seed
# The same --out as feedback-kinds-hopper.yaml: its true-reward cells and pairs at 350 and 700
# labels (the same names) are the baselines. Expected before it ran (notes/people.md): with
# demonstrations that hop, demos + 350 labels at least as good as 700 labels alone (0.94), as on
# HalfCheetah (1.80 against 1.07); the earlier Hopper result (0.16) came from a demonstrator
# that stood still. That came out at 0.79 (the demonstrator, 1,843, is below the 150k-step
# true-reward runs), so a stronger one was added, SAC on the true reward (notes/people.md):
#   rlhp train --env Hopper-v5 --reward true --algo sac --steps 200000 --seed 0 --sync --eval-every 50000 --run-dir runs/demos-src/Hopper-v5-sac
#   rlhp demos runs/demos-src/Hopper-v5-sac --episodes 10 --max-gap 0.1 --out runs/demos/Hopper-v5-sac.npz
name: demos-hopper
description: Hopper-v5 (TRPO), 150k steps, 10 demonstrations of a hopping policy + 350 labels, 3 seeds
envs:
  Hopper-v5: {steps: 150000}
labels: [350]
seeds: 3
variants:
  - {name: trpo-demos, args: {algo: trpo, demos: "runs/demos/{env}.npz"}}
  - {name: trpo-demos-sac, args: {algo: trpo, demos: "runs/demos/{env}-sac.npz"}}
