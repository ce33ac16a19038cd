# @package _global_
# The Fig. 8 comparison reduced to run on this 2-core CPU in about 15 minutes
# (timed 2026-12, see the PopSAN issue (6) report): fewer seeds, envs, updates
# and evaluation envs than antv4_popsan, and only PopSAN's own 256 width (the
# 512 width costs ~4x more per PopSAN update here). Everything else, PPO
# included, is antv4_popsan's. At this budget (~100 k transitions per run
# against the paper's 32.8 M) neither net has learned to walk: the ratios it
# reports show the pipeline, not the paper's result.
defaults:
  - antv4_popsan

name: antv4_popsan_quick
seeds: 4
grid:
  topologies:
    - [256]
    - [256, 256]
ppo:
  envs: 64                # paper: 4096
  updates: 100            # paper: 500
  eval_envs: 16           # one 1000-step episode each
executor:
  workers: 2
task:
  options:
    nthread: 1            # one MuJoCo thread per worker: two workers share the two cores
