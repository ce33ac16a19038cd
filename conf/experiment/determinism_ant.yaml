# @package _global_
# A small pinned-numerics ledger to retrain on other machines (results/determinism/):
# the Isaac-style Ant, ANN and SNN, one layer, two seeds, a few minutes of training.
defaults:
  - override /task: ant

name: determinism_ant
results_dir: results/determinism/ant
seeds: 2
grid:
  nets: [ann, snn]
  topologies: [[64]]
ppo:
  envs: 128
  updates: 8
  eval_envs: 8
executor:
  workers: 1
  threads_per_worker: 1
task:
  options:
    nthread: 1
    max_episode_steps: 200
report: false
