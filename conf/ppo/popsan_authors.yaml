# PopSAN's own PPO recipe (Tang et al., CoRL 2020), read from the authors'
# code: github.com/combra-lab/pop-spiking-deep-rl, popsan_drl/popsan_ppo/
# ppo_cuda_norm.py (train_mujoco_ppo's defaults and the __main__ call, commit
# 0965d8b) and core_norm.py / popsan.py beside it. The baseline arm of
# experiment/antv4_popsan.yaml (net popsan_authors); its popsan.* part
# (log-std, critic) is set there, beside the arm.
#
# Differences we keep, knowingly: their minibatches are 100 draws with
# replacement (np.random.randint), ours a permutation (each sample once per
# epoch); their probability ratio is per action dimension (log_prob not summed
# over the 8 actions), ours is the joint ratio of skrl, SB3 and CleanRL.
defaults:
  - ant_v4

envs: 10                   # num_envs=10
rollouts: 1000             # step_per_epoch=1000 steps of the 10 envs per update
updates: 1000              # while steps < 1e6 (vector steps): 1000 updates, 1e7 transitions
learning_epochs: 25        # ppo_epochs=25
mini_batches: 100          # batch_size=100 per minibatch: 10,000 samples / 100
shuffle: true              # ppo_iter draws minibatches at random (see above)
discount: 0.99             # gamma=0.99
gae_lambda: 0.95           # lam=0.95
learning_rate: 1.0e-5      # actor_lr=1e-5: spiking layers, decoder, encoder and log-std
critic_learning_rate: 1.0e-4  # critic_lr=1e-4
kl_target: 0.0             # fixed learning rates (plain Adam, no schedule)
grad_norm_clip: 0.0        # no gradient clipping
ratio_clip: 0.2            # clip_ratio=0.2
value_clip: 0.0            # critic_loss = (return - value)^2, not clipped
entropy_scale: 0.001       # beta=0.001
value_loss_scale: 0.5      # loss = 0.5 * critic_loss + actor_loss - beta * entropy
reward_scale: 1.0          # rewards used as the env returns them
state_scaler: false        # normalize_state(..., update=False) everywhere: the Welford
                           # statistics keep their start (mean 0, var 1), the identity
value_scaler: false        # the critic regresses the raw GAE returns
checkpoint_interval: 10000 # our best-checkpoint rule every 10 updates (their test_epochs=10); they keep no best agent
write_interval: 1000       # the rule's training-return window: one update
