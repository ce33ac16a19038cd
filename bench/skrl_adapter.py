"""Our batched Cartpole as a Gymnasium vector env, and skrl's Cartpole agent.

Used by bench/bench_skrl.py to run skrl's PPO on exactly our environment:

- :class:`CartpoleVectorEnv` exposes ``runners.envs.cartpole.Cartpole`` with
  one member as a ``gymnasium.vector.VectorEnv`` (same-step auto-reset, as our
  env does). Observations stay torch tensors, which skrl's
  ``GymnasiumWrapper`` passes through untouched; actions arrive as the numpy
  array the wrapper makes and are viewed as a tensor without a copy; rewards
  and flags go back as numpy views of our tensors. So the only work outside
  the two PPO implementations is the wrapper's own bookkeeping.
- :func:`make_skrl_agent` builds skrl's PPO the way skrl's Isaac Gym
  Cartpole example does (shared ELU trunk, linear heads, state-independent
  log-std, RunningStandardScaler on states and values, KL-adaptive LR) with
  the hyperparameters of a :class:`runners.spec.PPOConfig`.

Needs ``skrl==1.4.3`` (which brings tensorboard; it does not pull torch).
"""
from __future__ import annotations

import gymnasium
import numpy as np
import torch
from torch import nn

from runners.envs.cartpole import Cartpole
from runners.spec import PPOConfig


class CartpoleVectorEnv(gymnasium.vector.VectorEnv):
    """``Cartpole(seeds=[seed], envs=N)`` as a Gymnasium vector env of N envs.

    step(actions: np.ndarray [N, 1]) -> (obs torch [N, 4], reward np [N],
    terminated np [N] bool, truncated np [N] bool, info {}).
    """

    metadata = {"autoreset_mode": gymnasium.vector.AutoresetMode.SAME_STEP}

    def __init__(self, seed: int, envs: int, device="cpu"):
        self.env = Cartpole([seed], envs, device)
        self.device = self.env.device
        self.num_envs = envs
        self.single_observation_space = gymnasium.spaces.Box(-np.inf, np.inf, (Cartpole.obs_dim,), np.float32)
        self.single_action_space = gymnasium.spaces.Box(-1.0, 1.0, (Cartpole.act_dim,), np.float32)
        self.observation_space = gymnasium.vector.utils.batch_space(self.single_observation_space, envs)
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, envs)

    def reset(self, *, seed=None, options=None):
        return self.env.reset()[0], {}

    def step(self, actions):
        a = torch.as_tensor(actions, device=self.device).view(1, self.num_envs, Cartpole.act_dim)
        obs, reward, terminated, truncated = self.env.step(a)
        return obs[0], reward[0].cpu().numpy(), terminated[0].cpu().numpy(), truncated[0].cpu().numpy(), {}

    def close(self, **kwargs):
        pass


def make_skrl_agent(env, hidden: list[int], cfg: PPOConfig):
    """skrl 1.4.3 PPO for a wrapped env, as in skrl's Isaac Gym Cartpole example.

    env: a skrl-wrapped env; hidden: trunk widths (Linear + ELU each).
    Returns the agent (call a skrl trainer on it).
    """
    from skrl.agents.torch.ppo import PPO, PPO_DEFAULT_CONFIG
    from skrl.memories.torch import RandomMemory
    from skrl.models.torch import DeterministicMixin, GaussianMixin, Model
    from skrl.resources.preprocessors.torch import RunningStandardScaler
    from skrl.resources.schedulers.torch import KLAdaptiveLR

    class Shared(GaussianMixin, DeterministicMixin, Model):
        """skrl's shared-trunk actor-critic (examples/isaacgym/torch_cartpole_ppo.py)."""

        def __init__(self, observation_space, action_space, device):
            Model.__init__(self, observation_space, action_space, device)
            GaussianMixin.__init__(self, clip_actions=False, clip_log_std=True, min_log_std=-20, max_log_std=2,
                                   reduction="sum")
            DeterministicMixin.__init__(self, clip_actions=False)
            layers, n_in = [], self.num_observations
            for width in hidden:
                layers += [nn.Linear(n_in, width), nn.ELU()]
                n_in = width
            self.net = nn.Sequential(*layers)
            self.mean_layer = nn.Linear(n_in, self.num_actions)
            self.log_std_parameter = nn.Parameter(torch.zeros(self.num_actions))
            self.value_layer = nn.Linear(n_in, 1)
            self._shared_output = None

        def act(self, inputs, role):
            if role == "policy":
                return GaussianMixin.act(self, inputs, role)
            return DeterministicMixin.act(self, inputs, role)

        def compute(self, inputs, role):
            if role == "policy":
                self._shared_output = self.net(inputs["states"])
                return self.mean_layer(self._shared_output), self.log_std_parameter, {}
            shared = self.net(inputs["states"]) if self._shared_output is None else self._shared_output
            self._shared_output = None
            return self.value_layer(shared), {}

    device = env.device
    model = Shared(env.observation_space, env.action_space, device)
    memory = RandomMemory(memory_size=cfg.rollouts, num_envs=env.num_envs, device=device)
    ppo_cfg = PPO_DEFAULT_CONFIG.copy()
    ppo_cfg.update({
        "rollouts": cfg.rollouts,
        "learning_epochs": cfg.learning_epochs,
        "mini_batches": cfg.mini_batches,
        "discount_factor": cfg.discount,
        "lambda": cfg.gae_lambda,
        "learning_rate": cfg.learning_rate,
        "learning_rate_scheduler": KLAdaptiveLR,
        "learning_rate_scheduler_kwargs": {"kl_threshold": cfg.kl_target, "min_lr": cfg.lr_min,
                                           "max_lr": cfg.lr_max},
        "state_preprocessor": RunningStandardScaler,
        "state_preprocessor_kwargs": {"size": env.observation_space, "device": device,
                                      "clip_threshold": cfg.scaler_clip},
        "value_preprocessor": RunningStandardScaler,
        "value_preprocessor_kwargs": {"size": 1, "device": device, "clip_threshold": cfg.scaler_clip},
        "random_timesteps": 0,
        "learning_starts": 0,
        "grad_norm_clip": cfg.grad_norm_clip,
        "ratio_clip": cfg.ratio_clip,
        "value_clip": cfg.value_clip,
        "clip_predicted_values": cfg.value_clip > 0,
        "entropy_loss_scale": cfg.entropy_scale,
        "value_loss_scale": cfg.value_loss_scale,
        "kl_threshold": 0,
        "rewards_shaper": lambda rewards, timestep, timesteps: rewards * cfg.reward_scale,
        "time_limit_bootstrap": False,
        # No TensorBoard files or checkpoints: the benchmark times PPO, not logging.
        "experiment": {**PPO_DEFAULT_CONFIG["experiment"], "write_interval": 0, "checkpoint_interval": 0},
    })
    return PPO(models={"policy": model, "value": model}, memory=memory, cfg=ppo_cfg,
               observation_space=env.observation_space, action_space=env.action_space, device=device)


def skrl_mean_action(agent):
    """The deterministic policy of a trained skrl agent: obs [K=1, N, 4] raw -> mean action [1, N, 1]."""

    @torch.no_grad()
    def act(obs: torch.Tensor) -> torch.Tensor:
        _, _, outputs = agent.policy.act({"states": agent._state_preprocessor(obs[0])}, role="policy")
        agent.policy._shared_output = None
        return outputs["mean_actions"].unsqueeze(0)

    return act
