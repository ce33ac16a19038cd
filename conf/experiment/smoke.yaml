# @package _global_
# A few tiny Cartpole runs (seconds): for tests and for checking an install.
defaults:
  - override /task: cartpole

name: smoke
seeds: 2
grid:
  nets: [ann, snn]
  topologies: [[8], [8, 8]]
ppo:
  envs: 16
  rollouts: 8
  updates: 3
  learning_epochs: 2
  eval_envs: 4
executor:
  workers: 2
