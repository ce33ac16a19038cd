# @package _global_
# A small pinned-numerics ledger to retrain on other machines (results/determinism/):
# Cartpole ANN and SNN, one and two layers, two seeds each, minutes of training.
defaults:
  - override /task: cartpole

name: determinism_cartpole
results_dir: results/determinism/cartpole
seeds: 2
grid:
  nets: [ann, snn]
  topologies: [[64], [64, 64]]
ppo:
  envs: 256
  updates: 30
  eval_envs: 32
executor:
  workers: 1
  threads_per_worker: 1
report: false
