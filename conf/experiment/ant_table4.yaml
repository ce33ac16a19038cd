# @package _global_
# Table 4 and the depth claim on the Isaac-style Ant at the paper's budget:
# width 256 at depths 1, 2 and 4, ANN and SNN, 5 seeds, in seed rounds.
# PPO is ppo/ant.yaml unchanged (4096 envs x 16 rollouts x 500 updates = 32.8 M
# transitions per run). Sized for one core beside another study: one worker,
# one torch thread and one MuJoCo thread (measured per cell in BENCHMARKS.md,
# "Ant cells"). Final policies are kept (checkpoints=true) so later analyses
# can re-evaluate them; mid-run checkpoints every 10 minutes make a stop cost
# at most that much of a run (runners/resume.py).
defaults:
  - override /task: ant

name: ant_table4
seeds: 5                  # the paper: 20; 5 rounds is this study's goal, 3 its minimum
grid:
  nets: [ann, snn]
  topologies:
    - [256]
    - [256, 256]
    - [256, 256, 256, 256]
ppo:
  eval_envs: 256          # one deterministic episode (<= 1000 steps) in each of 256 envs, per policy
checkpoints: true
executor:
  workers: 1
  threads_per_worker: 1
task:
  options:
    nthread: 1            # one MuJoCo thread: the other core runs the Cartpole grid
