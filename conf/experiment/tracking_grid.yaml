# @package _global_
# Multimodal tracking (Fig. 7): 30 topologies x 20 seeds x {SG, LSG} = 1200 runs.
defaults:
  - override /task: tracking
  - override /grid: paper

name: tracking_grid
seeds: 20                 # SPEC §1: 20 seeds
grid:
  nets: [sg, lsg]         # paper Fig. 7: SG (left) vs LSG (right)
