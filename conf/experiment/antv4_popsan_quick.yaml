# @package _global_
# The Fig. 8 comparison reduced to run on this 2-core CPU in about an hour
# when the machine is otherwise idle (measured 2026-12-17, 2 workers: 27 of its
# 30 runs in 53 min; per run SNN 27-71 s, PopSAN 59-129 s, PopSAN under its
# authors' recipe 265-740 s, which has 8x the gradient steps): fewer seeds, envs, updates and
# evaluation envs than antv4_popsan, and only PopSAN's own 256 width (512
# costs several times more per PopSAN update here). Everything else, PPO
# included, is antv4_popsan's.
# At this budget (82 k transitions per run against the paper's 32.8 M) neither
# net has learned to walk: its ratios show the pipeline, not the paper's result.
defaults:
  - antv4_popsan

name: antv4_popsan_quick
seeds: 5                  # paper: 20
grid:
  topologies:
    - [256]
    - [256, 256]
ppo:
  envs: 32                # paper: 4096. Few envs, more updates: more policy steps per transition
  updates: 160            # paper: 500; 32 x 16 x 160 = 82 k transitions
  eval_envs: 16           # paper: 4096; one episode (<= 1000 steps) each
executor:
  workers: 2
task:
  options:
    nthread: 1            # one MuJoCo thread per worker: two workers share the two cores
arms:
  popsan_authors:
    settings:
      ppo:                # the authors' recipe at this budget: 10 x 1000 x 8 = 80 k transitions
        updates: 8        # their 1000
        checkpoint_interval: 1000  # the best-checkpoint rule after every update (10 updates would outlast the run)
        eval_envs: 16     # evaluated like the other arms
