# Tracking is self-supervised: PPO is not used. Its training settings (Table 1:
# batch 32, lr 1e-3) are in task/tracking.yaml under `options`. This file exists
# because the ppo group follows the task choice (config.yaml: `ppo: ${task}`).
{}
