# @package _global_
# Beyond the paper: can the Cartpole ANN collapses be removed? The three ANN
# cells that collapse most often in our runs and in skrl's ([32], [128],
# [32, 32]; about a third of seeds), 20 seeds each, at the paper's budget.
# Run it once per value-scaler rule; each arm is its own sweep folder:
#   python -m sweep +experiment=collapse_study                                   # skrl's rule
#   python -m sweep +experiment=collapse_study ppo.value_scaler_update=returns   # returns only
#   python -m analysis results/collapse_study/values_and_returns results/collapse_study/returns
defaults:
  - override /task: cartpole

name: collapse_study
results_dir: results/collapse_study/${ppo.value_scaler_update}
seeds: 20
grid:
  nets: [ann]
  topologies: [[32], [128], [32, 32]]
executor:
  workers: 1
  threads_per_worker: 1
