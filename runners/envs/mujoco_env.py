"""The batched-env loop shared by the MuJoCo tasks (``ant``, ``ant_v4``).

A task subclasses :class:`MujocoEnv` and supplies three torch functions of the
backend's tensors: the initial state of resetting envs, the observation, and
the reward with its termination flag. This class owns the rest of the
BatchedEnv contract (runners/envs/base.py): action clipping, episode counters,
time-outs, auto-reset with ``final_obs``, per-member random streams, and the
[members, envs] <-> flat-simulation reshapes. Nothing here syncs with the host
except the CPU backend's reset (which needs the ids anyway).
"""
from __future__ import annotations

import torch

from ..rng import Stream, member_generators
from .base import EnvState
from .mujoco_backend import make_backend


def parse_options(options: dict) -> dict:
    """Task options as they come from YAML: ``dtype`` may be a name ("float64")."""
    options = dict(options)
    if isinstance(options.get("dtype"), str):
        options["dtype"] = getattr(torch, options["dtype"])
    return options


class MujocoEnv(EnvState):
    """Base of a batched MuJoCo task over [members, envs].

    Subclasses set ``obs_dim``, ``act_dim``, ``salt`` and implement
    ``_initial_state``, ``_observe``, ``_reward`` and optionally ``_on_reset``.

    Backend options (``task_options`` of a RunSpec):
      backend: ``cpu`` (mujoco.batch) or ``warp`` (MuJoCo Warp, needs CUDA).
      nthread: MuJoCo threads of the cpu backend; 0 = all cores.
      dtype: dtype of the observations and rewards the agent sees (float32).
      warp_device: ``"cpu"`` forces Warp onto the CPU (tests only).
      nconmax, njmax: Warp's per-world contact and constraint capacities.
    """

    obs_dim: int
    act_dim: int
    salt: Stream
    STATE = ("steps", "actions", "final_obs")
    """Extended by a task with the tensors its reward carries across steps."""

    def __init__(self, model, seeds: list[int], envs: int, device, nstep: int,
                 max_episode_steps: int, backend: str = "cpu", nthread: int = 0,
                 dtype: torch.dtype = torch.float32, warp_device: str | None = None,
                 nconmax: int | None = None, njmax: int | None = None):
        self.members, self.envs = len(seeds), envs
        self.device = torch.device(device)
        self.dtype = dtype
        self.max_episode_steps = max_episode_steps
        self.model = model
        self.sim = make_backend(model, self.members * envs, nstep, backend, nthread, self.device,
                                warp_device=warp_device, nconmax=nconmax, njmax=njmax)
        # Reset noise is drawn where the physics lives, so a Warp env never
        # moves it across devices; the streams are per member (runners/rng.py).
        self.gens = member_generators(seeds, self.sim.device, salt=self.salt)
        shape = (self.members, envs)
        self.steps = torch.zeros(shape, dtype=torch.long, device=self.sim.device)
        self.final_obs = torch.zeros(*shape, self.obs_dim, dtype=dtype, device=self.device)
        self.actions = torch.zeros(*shape, self.act_dim, dtype=self.sim.dtype, device=self.sim.device)

    # ---- mid-run checkpoints ----------------------------------------------------
    @property
    def resumable(self) -> bool:
        """Whether :meth:`state_dict` captures the physics (not on Warp)."""
        return self.sim.resumable

    def state_dict(self) -> dict:
        """The env's tensors and streams, and every simulation's integration state."""
        return {**super().state_dict(), "sim": self.sim.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        self.sim.load_state_dict(state["sim"])

    # ---- views ---------------------------------------------------------------
    def _mn(self, t: torch.Tensor) -> torch.Tensor:
        """[S, ...] -> [members, envs, ...] (a view)."""
        return t.view(self.members, self.envs, *t.shape[1:])

    @property
    def qpos(self) -> torch.Tensor:
        """[M, N, nq] live physics state."""
        return self._mn(self.sim.qpos)

    @property
    def qvel(self) -> torch.Tensor:
        """[M, N, nv] live physics state."""
        return self._mn(self.sim.qvel)

    # ---- task hooks ----------------------------------------------------------
    def _initial_state(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Draw reset states for every env: (qpos [M, N, nq], qvel [M, N, nv]).
        Called once per step (and per reset), drawing for all envs whether or
        not they reset, so member k's stream never depends on other members."""
        raise NotImplementedError

    def _observe(self) -> torch.Tensor:
        """[M, N, obs_dim] in the backend dtype, from the current views."""
        raise NotImplementedError

    def _reward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """After a step: (reward [M, N], terminated [M, N] bool)."""
        raise NotImplementedError

    def _on_reset(self, mask: torch.Tensor) -> None:
        """Hook run after the rows in mask [M, N] were reset (before observing)."""

    # ---- BatchedEnv ----------------------------------------------------------
    def _out(self, t: torch.Tensor) -> torch.Tensor:
        return t.to(device=self.device, dtype=self.dtype)

    def _reset_rows(self, mask: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> torch.Tensor:
        """Reset rows in mask [M, N] to (qpos, qvel); returns obs [M, N, D]
        (backend dtype) valid in those rows."""
        self.sim.reset(mask.reshape(-1), qpos.reshape(self.members * self.envs, -1),
                       qvel.reshape(self.members * self.envs, -1))
        self.steps.masked_fill_(mask, 0)
        self.actions.masked_fill_(mask[..., None], 0.0)
        self._on_reset(mask)
        return self._observe()

    def reset(self) -> torch.Tensor:
        """Reset every env from the task's reset distribution. Returns obs [M, N, D]."""
        mask = torch.ones(self.members, self.envs, dtype=torch.bool, device=self.sim.device)
        return self._out(self._reset_rows(mask, *self._initial_state()))

    def set_state(self, qpos: torch.Tensor, qvel: torch.Tensor,
                  mask: torch.Tensor | None = None) -> torch.Tensor:
        """Start new episodes from given states: qpos [M, N, nq], qvel [M, N, nv]
        (rows where mask [M, N] is true, default all), as Gymnasium's
        reset + set_state does (fresh data, then mj_forward). Returns obs
        [M, N, D], valid in the masked rows."""
        dev = self.sim.device
        if mask is None:
            mask = torch.ones(self.members, self.envs, dtype=torch.bool, device=dev)
        obs = self._reset_rows(mask.to(dev), torch.as_tensor(qpos, device=dev),
                               torch.as_tensor(qvel, device=dev))
        return self._out(obs)

    def step(self, actions: torch.Tensor):
        """actions [M, N, act_dim] (clipped to [-1, 1] here). Returns (obs [M, N, D],
        reward [M, N], terminated [M, N], truncated [M, N]) with auto-reset."""
        a = actions.to(device=self.sim.device, dtype=self.sim.dtype).clamp(-1.0, 1.0)
        self.actions = a
        self.sim.step(a.reshape(self.members * self.envs, self.act_dim))
        obs = self._observe()
        reward, terminated = self._reward(obs)
        self.steps += 1
        truncated = self.steps >= self.max_episode_steps
        done = terminated | truncated
        self.final_obs = self._out(obs)
        # Draw every step, used or not: keeps member streams independent
        # without asking the device which rows reset.
        qpos0, qvel0 = self._initial_state()
        if self.sim.device.type != "cpu" or bool(done.any()):
            reset_obs = self._reset_rows(done, qpos0, qvel0)
            obs = torch.where(done[..., None], reset_obs, obs)
        return self._out(obs), self._out(reward), terminated.to(self.device), truncated.to(self.device)
