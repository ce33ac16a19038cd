# @package _global_
# A reduced Cartpole grid for a 2-core CPU: 6 topologies (widths 32 and 128 x
# depths 1, 2, 4) x 3 seeds x {ANN, SNN} = 36 runs at the paper's budget
# (ppo/cartpole.yaml, 100 updates), 2 workers x 1 thread, then the full report.
# Sized from measured CPU time per 100-update run at 1 thread (2026-12):
# ANN 6-63 s, SNN 11-115 s; ~385 s per seed for both nets, so ~1150 s of
# CPU over 2 workers = ~10 min, plus worker start and the report. One full run
# here took 48 min, but with the 2 cores shared by other jobs (load average
# 9-14); all 36 runs ok, median eval return per cell: SNN 464-487, ANN 16-499.
defaults:
  - override /task: cartpole

name: quick
seeds: 3
seeds_per_job: 1
grid:
  nets: [ann, snn]
  topologies:
    - [32]
    - [128]
    - [32, 32]
    - [128, 128]
    - [32, 32, 32, 32]
    - [128, 128, 128, 128]
executor:
  workers: 2
  threads_per_worker: 1
