# The paper's Fig. 2 grid for the robotics tasks (Christiano et al. 2017, §3.1.1): RL from 350, 700
# and 1400 synthetic labels against RL on the true reward, 8 MuJoCo tasks, 5 seeds.
# 8 × (3 budgets + true baseline) × 5 seeds = 160 cells; for a cluster:
#   rlhp sweep benchmarks/specs/paper-mujoco.yaml --out /shared/runs/paper --ray auto
# Step budgets are rl-baselines3-zoo's training budgets for PPO on these tasks (1M for the
# locomotion tasks), shorter for the pendulums and Reacher, which learn far sooner; the paper's
# TRPO runs are longer. Run paper-ablations.yaml into the same --out: its `true` and `full` cells
# are the same cells and are not run twice.
name: paper-mujoco
envs:
  HalfCheetah-v5: {steps: 1000000, args: {initial-labels: 25%}}   # the paper's (the preset has 50%)
  Hopper-v5: {steps: 1000000}
  Walker2d-v5: {steps: 1000000}
  Swimmer-v5: {steps: 1000000, args: {initial-labels: 25%}}   # the paper's (the preset has 50%)
  Ant-v5: {steps: 1000000}
  Reacher-v5: {steps: 300000}
  InvertedPendulum-v5: {steps: 100000, args: {eval-every: 10000}}
  InvertedDoublePendulum-v5: {steps: 300000}
labels: [350, 700, 1400]
seeds: 5
variants: [true, full]
args: {sync: true, eval-every: 50000}
