"""PPO with skrl 1.4 semantics (docs/ppo.md), for K stacked members at once.

Shapes: K members, N envs per member, T rollout steps, A action dims, S the
model's state size (0 for stateless models). Rollout tensors are time-major
``[T, K, N, ...]``. Every loss is a per-member mean; the total loss is their
sum, so member k's gradient is exactly its own.

Recurrent state is generic: the model maps (obs, state) -> (mean, value,
state). The rollout stores the state each step started from; the update
recomputes sequences of ``bptt`` steps from the stored state at each sequence
start, resetting where an episode ended inside (bptt = 1: every sample from
its own stored state). A stateless model just has S = 0.
"""
from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field
from typing import Callable, Iterable, NamedTuple

import numpy as np
import torch

from .networks import MemberModel
from .numerics import pin_compiler
from .optim import MemberAdam, kl_adaptive
from .ppo_loss import HALF_LOG_2PI, clipped_loss
from .resume import CheckpointError, MidRunCheckpoints, generator_states, set_generator_states
from .scaler import RunningScaler
from .spec import PPOConfig

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0
UPDATE_STATS = ("policy_loss", "value_loss", "kl", "entropy")
"""The per-member statistics :meth:`PPO.update` returns besides ``lr``."""
COMPILED_SHAPES = 1024
"""With ppo.compile: how many loss graphs (distinct shapes) one process keeps compiled."""


def gaussian_log_prob(actions: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor,
                      member_dim: int = 0) -> torch.Tensor:
    """Diagonal Gaussian log-density summed over action dims.

    actions, mean: [K, ..., A] (``member_dim`` 0; else K at that dim, e.g.
    [L, K, b, A] with 1); log_std: [K, A] (already clamped) -> actions' shape without A.
    """
    shape = [1] * mean.dim()
    shape[member_dim], shape[-1] = log_std.shape
    ls = log_std.view(shape)
    z = (actions - mean) * torch.exp(-ls)
    return (-0.5 * z * z - ls - HALF_LOG_2PI).sum(-1)


def _weighted(share: float, x: torch.Tensor) -> torch.Tensor:
    """share * x; x itself for a share of 1 (the same values, one op and its gradient fewer)."""
    return x if share == 1.0 else share * x


def compute_gae(rewards: torch.Tensor, dones: torch.Tensor, values: torch.Tensor,
                last_values: torch.Tensor, discount: float, lam: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalised advantage estimation, skrl's recursion.

    rewards, dones, values: [T, ...]; last_values: [...] (value of the state
    after the last step). A_t = r_t - V_t + g (1 - d_t) (V_{t+1} + lam A_{t+1}).
    Returns (returns = A + V, advantages), both [T, ...], unnormalised.
    """
    # The step-independent factors for all steps at once (the same elementwise
    # values as per step), the steps stacked at the end: fewer ops per step.
    running = torch.zeros_like(last_values)
    delta = (rewards - values).unbind(0)
    keep = (discount * (~dones).to(rewards.dtype)).unbind(0)
    next_values = torch.cat([values[1:], last_values.unsqueeze(0)]).unbind(0)
    adv = [running] * rewards.shape[0]
    for t in reversed(range(rewards.shape[0])):
        running = delta[t] + keep[t] * (next_values[t] + lam * running)
        adv[t] = running
    adv = torch.stack(adv)
    return adv + values, adv


def normalize_per_member(x: torch.Tensor) -> torch.Tensor:
    """x: [T, K, N] -> (x - mean) / (std + 1e-8) with member k's own statistics."""
    flat = x.transpose(0, 1).reshape(x.shape[1], -1)
    mean = flat.mean(1).view(1, -1, 1)
    std = flat.std(1).view(1, -1, 1)
    return (x - mean) / (std + 1e-8)


@dataclass
class Rollout:
    """One update's worth of transitions, [T, K, N, ...]."""

    obs: torch.Tensor        # [T, K, N, obs_dim], raw (unscaled)
    state: torch.Tensor      # [T, K, N, S], model state before each step
    actions: torch.Tensor    # [T, K, N, A], unclipped
    log_prob: torch.Tensor   # [T, K, N]
    values: torch.Tensor     # [T, K, N], denormalised
    rewards: torch.Tensor    # [T, K, N], scaled by reward_scale
    dones: torch.Tensor      # [T, K, N] bool, terminated | truncated


class Batch(NamedTuple):
    """The training samples of one update, as sequences of L = ``bptt`` steps
    (PureJaxRL's ``Transition``). B sequences per member; sample dim 2 (1 for
    ``state``) is sequence-major, so a contiguous slice of it is a minibatch."""

    obs: torch.Tensor         # [L, K, B, obs_dim], raw or scaled (see PPO.update)
    state: torch.Tensor       # [K, B, S], the model state at each sequence's start
    dones: torch.Tensor       # [L, K, B] bool, the episode ended after this step
    actions: torch.Tensor     # [L, K, B, A]
    log_prob: torch.Tensor    # [L, K, B], under the policy that acted
    values: torch.Tensor      # [L, K, B], the acting critic's values, normalised
    returns: torch.Tensor     # [L, K, B], GAE returns, normalised
    advantages: torch.Tensor  # [L, K, B], per-member normalised

    def samples(self, sl: slice) -> "Batch":
        """The sequences ``sl`` of every field (this batch itself where ``sl`` covers it)."""
        if sl.step is None and (sl.start or 0) == 0 and (sl.stop is None or sl.stop >= self.obs.shape[2]):
            return self
        return Batch(self.obs[:, :, sl], self.state[:, sl], *(x[:, :, sl] for x in self[2:]))

    def take(self, idx: torch.Tensor) -> "Batch":
        """Member k's sequences ``idx[k]`` of every field; idx: [K, b] long."""
        def along(x: torch.Tensor, dim: int) -> torch.Tensor:
            shape = [1] * x.dim()
            shape[dim - 1], shape[dim] = idx.shape
            index = idx.view(shape).expand(*x.shape[:dim], idx.shape[1], *x.shape[dim + 1:])
            return torch.gather(x, dim, index)
        return Batch(along(self.obs, 2), along(self.state, 1), *(along(x, 2) for x in self[2:]))


@dataclass
class EpisodeTracker:
    """Raw (unscaled) return and length of the episodes running in each env
    (ret, length: [K, N]), and per-member sums over the episodes finished
    since the last flush."""

    ret: torch.Tensor
    length: torch.Tensor
    sums: torch.Tensor | None = None
    """[3, K]: finished episodes' total return, total length and count."""
    keep_finished: bool = False
    """Keep each step's finished returns for :meth:`take_finished` (the
    best-checkpoint rule needs them; nothing else does)."""
    finished: list[tuple[torch.Tensor, torch.Tensor]] = field(default_factory=list)
    """Per step since the last :meth:`take_finished`: (returns [K, N], done [K, N])."""

    def add(self, reward: torch.Tensor, done: torch.Tensor) -> None:
        self.ret += reward
        self.length += 1
        d = done.to(self.ret.dtype)
        step = torch.stack([(self.ret * d).sum(1), (self.length * d).sum(1), d.sum(1)])
        self.sums = step if self.sums is None else self.sums + step
        if self.keep_finished:
            self.finished.append((self.ret.clone(), done))
        self.ret = torch.where(done, torch.zeros_like(self.ret), self.ret)
        self.length = torch.where(done, torch.zeros_like(self.length), self.length)

    def flush(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-member mean return and length of the episodes finished since the
        last flush: ([K], [K]), NaN for a member with none."""
        total_return, total_length, n = self.sums
        self.sums = None
        return total_return / n, total_length / n

    def take_finished(self) -> tuple[np.ndarray, np.ndarray]:
        """The steps since the last call, on the host: (returns, done), each [T, K, N];
        returns[t, k, n] is the finished episode's return where done[t, k, n]."""
        ret = torch.stack([r for r, _ in self.finished]).cpu().numpy()
        done = torch.stack([d for _, d in self.finished]).cpu().numpy()
        self.finished = []
        return ret, done


class BestCheckpoint:
    """skrl 1.4's ``best_agent`` rule, per member (skrl/agents/torch/base.py).

    skrl's agent keeps the returns of the last 100 finished episodes (all
    envs, in env order within a step). At every timestep on which that list is
    non-empty it appends its mean to "Reward / Total reward (mean)", and it
    clears that series every ``write_interval`` timesteps. Every
    ``checkpoint_interval`` timesteps (after that step's PPO update, before the
    clearing) the mean of the series is the checkpoint's score (-2**31 if the
    series is empty), and the modules are kept as the best when the score is
    strictly above the best so far. Timesteps count environment steps per env
    from 1. ``checkpoint_interval`` must be a multiple of the rollout length, so
    every checkpoint falls right after an update, as in skrl's examples
    (Cartpole 80 = 5 updates, Ant 400 = 25 updates).

    Kept: the state dicts of the model and of both scalers at the best
    checkpoint of each member (rows of member k copied when k improves).
    """

    NONE = -(2 ** 31)

    def __init__(self, members: int, checkpoint_interval: int, write_interval: int):
        """checkpoint_interval: a multiple of the rollout length (runners.validation.check_spec)."""
        self.checkpoint_interval, self.write_interval = checkpoint_interval, write_interval
        self.recent = [deque(maxlen=100) for _ in range(members)]
        self.series: list[list[float]] = [[] for _ in range(members)]
        self.score = np.full(members, float(self.NONE))
        self.update = [None] * members
        """Per member: the update after which its best checkpoint was taken (None: none yet)."""
        self.state: dict[str, dict[str, torch.Tensor]] | None = None
        self.timestep = 0

    def observe(self, returns: np.ndarray, done: np.ndarray, update: int,
                snapshot: Callable[[], dict[str, dict[str, torch.Tensor]]],
                active: np.ndarray | None = None) -> None:
        """Advance over one rollout's steps (returns, done: [T, K, N], from
        :meth:`EpisodeTracker.take_finished`), after update number ``update``.
        ``active: [K]``: members still training; a diverged member keeps the
        best checkpoint it had (its episodes since ran on frozen or NaN weights)."""
        improved = np.zeros(len(self.recent), dtype=bool)
        for t in range(returns.shape[0]):
            self.timestep += 1
            for k, recent in enumerate(self.recent):
                if done[t, k].any():
                    recent.extend(returns[t, k][done[t, k]].tolist())
                if recent:
                    self.series[k].append(float(np.mean(np.array(recent))))
            if self.checkpoint_interval > 0 and self.timestep % self.checkpoint_interval == 0:
                for k, series in enumerate(self.series):
                    score = float(np.mean(series)) if series else float(self.NONE)
                    if score > self.score[k] and (active is None or active[k]):
                        self.score[k], self.update[k] = score, update
                        improved[k] = True
            if self.write_interval > 0 and self.timestep % self.write_interval == 0:
                self.series = [[] for _ in self.recent]
        if improved.any():
            self._keep(snapshot(), torch.from_numpy(improved))

    def state_dict(self) -> dict:
        """The rule's whole state, for a mid-run checkpoint (runners/resume.py)."""
        return {"recent": [list(r) for r in self.recent], "series": [list(x) for x in self.series],
                "score": torch.from_numpy(self.score.copy()), "update": list(self.update),
                "state": self.state, "timestep": self.timestep}

    def load_state_dict(self, state: dict) -> None:
        if len(state["recent"]) != len(self.recent):
            raise ValueError(f"best-checkpoint state for {len(state['recent'])} members, "
                             f"this job has {len(self.recent)}")
        for mine, saved in zip(self.recent, state["recent"]):
            mine.clear()
            mine.extend(saved)
        self.series = [list(x) for x in state["series"]]
        self.score = state["score"].numpy().copy()
        self.update = list(state["update"])
        self.state = state["state"]
        self.timestep = int(state["timestep"])

    def _keep(self, current: dict[str, dict[str, torch.Tensor]], rows: torch.Tensor) -> None:
        if self.state is None:
            self.state = {part: {key: v.detach().clone() for key, v in sd.items()} for part, sd in current.items()}
            return
        for part, sd in current.items():
            for key, v in sd.items():
                kept = self.state[part][key]
                kept[rows.to(kept.device)] = v.detach()[rows.to(v.device)]


class PPO:
    """The agent: model, scalers, optimizer and per-member learning rates."""

    def __init__(self, model: MemberModel, cfg: PPOConfig, obs_dim: int, device, gens: list[torch.Generator],
                 shuffle_gens: list[torch.Generator] | None = None):
        """gens: the members' action-noise generators; shuffle_gens: their
        minibatch-order generators (CPU), needed with ``cfg.shuffle``."""
        self.model, self.cfg, self.device, self.gens = model, cfg, device, gens
        if cfg.shuffle and shuffle_gens is None:
            raise ValueError("ppo.shuffle needs the members' shuffle generators")
        self.shuffle_gens = shuffle_gens
        k = model.members
        self.obs_scaler = RunningScaler(k, obs_dim, device, clip=cfg.scaler_clip, enabled=cfg.state_scaler)
        self.value_scaler = RunningScaler(k, 1, device, clip=cfg.scaler_clip, enabled=cfg.value_scaler)
        self.opt = MemberAdam(list(model.parameters()), torch.full((k,), cfg.learning_rate, device=device),
                              lr_scale=self._lr_scale(model, cfg))
        self.active = torch.ones(k, dtype=torch.bool, device=device)
        self.reasons: list[str | None] = [None] * k
        self.spike_rates: torch.Tensor | None = None
        """[K, layers]: the last rollout's firing rates of an SNN's hidden layers (None for other
        nets, and when :attr:`count_spikes` is off)."""
        self.count_spikes = False
        """Whether rollouts count an SNN's spikes: set by :func:`train` only where someone reads the
        rows (``on_update``), since the counting adds ops to every rollout step."""
        self.loss = self._loss
        if cfg.compile:
            # One graph per shape (topology, members, chunk), cached on disk across
            # processes. A sweep worker meets many shapes in one process: past
            # dynamo's default of 8 per function it would silently run eager.
            dynamo = torch._dynamo.config
            dynamo.recompile_limit = max(dynamo.recompile_limit, COMPILED_SHAPES)
            dynamo.accumulated_recompile_limit = max(dynamo.accumulated_recompile_limit, COMPILED_SHAPES)
            pin_compiler()
            self.loss = torch.compile(self._loss, dynamic=False)

    def state_dicts(self) -> dict[str, dict[str, torch.Tensor]]:
        """What a checkpoint holds: model and scaler statistics, each with a leading member dim."""
        return {"model": self.model.state_dict(), "obs_scaler": self.obs_scaler.state_dict(),
                "value_scaler": self.value_scaler.state_dict()}

    def load_state_dicts(self, state: dict[str, dict[str, torch.Tensor]]) -> None:
        """Inverse of :meth:`state_dicts`."""
        self.model.load_state_dict(state["model"])
        self.obs_scaler.load_state_dict(state["obs_scaler"])
        self.value_scaler.load_state_dict(state["value_scaler"])

    def training_state(self) -> dict:
        """Everything training changes: weights, scalers, optimizer (moments,
        step count, learning rates), which members are still active and why
        not, and the action-noise and shuffle streams."""
        return {**{part: {k: v.detach().clone() for k, v in sd.items()} for part, sd in self.state_dicts().items()},
                "opt": self.opt.state_dict(), "active": self.active.clone(), "reasons": list(self.reasons),
                "gens": generator_states(self.gens), "shuffle_gens": generator_states(self.shuffle_gens)}

    def load_training_state(self, state: dict) -> None:
        """Inverse of :meth:`training_state`."""
        self.load_state_dicts(state)
        self.opt.load_state_dict(state["opt"])
        self.active = state["active"].to(self.active.device).clone()
        self.reasons = list(state["reasons"])
        set_generator_states(self.gens, state["gens"])
        set_generator_states(self.shuffle_gens, state["shuffle_gens"])

    # -- acting -----------------------------------------------------------
    def policy(self, obs: torch.Tensor, state: torch.Tensor):
        """obs: [K, N, obs_dim] raw -> (mean [K,N,A], value [K,N] denormalised, new state)."""
        mean, value, new_state = self.model(self.obs_scaler.normalize(obs), state)
        value = self.value_scaler.denormalize(value.unsqueeze(-1)).squeeze(-1)
        return mean, value, new_state

    def log_std(self) -> torch.Tensor:
        return self.model.log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)

    def sample(self, mean: torch.Tensor, spread: tuple[torch.Tensor, torch.Tensor] | None = None
               ) -> tuple[torch.Tensor, torch.Tensor]:
        """Gaussian actions [K, N, A] (member k's noise from its own stream) and their log-probs [K, N].
        ``spread``: :meth:`spread`'s (log-std, std) where the caller keeps them over many steps."""
        noise = torch.empty_like(mean)
        for k, g in enumerate(self.gens):
            noise[k].normal_(generator=g)
        ls, std = spread if spread is not None else self.spread()
        actions = mean + noise * std
        return actions, gaussian_log_prob(actions, mean, ls)

    def spread(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The clamped log-std [K, A] and the std [K, 1, A] that scales the noise."""
        ls = self.log_std()
        return ls, torch.exp(ls).unsqueeze(1)

    @torch.no_grad()
    def collect(self, env, obs: torch.Tensor, state: torch.Tensor, tracker: EpisodeTracker):
        """Run T steps. Returns (rollout, next obs, next state)."""
        cfg = self.cfg
        buf = {k: [] for k in ("obs", "state", "actions", "log_prob", "values", "rewards", "dones")}
        all_active = bool(self.active.all())  # it changes only in an update
        spread = self.spread()  # so do the weights
        counting = self.count_spikes and hasattr(self.model, "count_spikes")  # an SNN, for the live curves
        if counting:
            self.model.count_spikes()
        for _ in range(cfg.rollouts):
            mean, value, new_state = self.policy(obs, state)
            actions, logp = self.sample(mean, spread)
            # A diverged member stops acting: zero actions keep its envs finite.
            actions_env = actions if all_active else torch.where(self.active.view(-1, 1, 1), actions,
                                                                 torch.zeros_like(actions))
            next_obs, reward, terminated, truncated = env.step(actions_env)
            done = terminated | truncated
            tracker.add(reward, done)
            for key, val in (("obs", obs), ("state", state), ("actions", actions), ("log_prob", logp),
                             ("values", value), ("rewards", reward), ("dones", done)):
                buf[key].append(val)
            obs = next_obs
            # (a stateless model's state has no entries to reset)
            state = new_state * (~done).unsqueeze(-1).to(new_state.dtype) if new_state.numel() else new_state
        roll = {k: torch.stack(v) for k, v in buf.items()}
        roll["rewards"] = roll["rewards"] * cfg.reward_scale  # elementwise: the same values as per step
        self.spike_rates = self.model.take_spike_rates() if counting else None
        return Rollout(**roll), obs, state

    # -- learning ---------------------------------------------------------
    def _sequences(self, x: torch.Tensor) -> torch.Tensor:
        """[T, K, N, ...] -> [L, K, (T/L)*N, ...]: sample j = sequence-major
        (time-major over sequence starts), so contiguous slices are time-major."""
        t, k, n = x.shape[:3]
        seq = self.cfg.bptt  # divides T (runners.validation.check_spec)
        rest = x.shape[3:]
        x = x.reshape(t // seq, seq, k, n, *rest)       # [T/L, L, K, N, ...]
        x = x.permute(1, 2, 0, 3, *range(4, x.dim()))  # [L, K, T/L, N, ...]
        return x.reshape(seq, k, (t // seq) * n, *rest)

    @torch.no_grad()
    def batch(self, roll: Rollout, last_obs: torch.Tensor, last_state: torch.Tensor) -> Batch:
        """The rollout's training samples: GAE returns and advantages (the
        value scaler absorbing values and/or returns, ``value_scaler_update``),
        cut into sequences of ``bptt`` steps. Observations stay raw: the
        observation scaler is updated during the first epoch (:meth:`update`)."""
        cfg = self.cfg
        _, last_values, _ = self.policy(last_obs, last_state)
        returns, adv = compute_gae(roll.rewards, roll.dones, roll.values, last_values,
                                   cfg.discount, cfg.gae_lambda)
        adv = normalize_per_member(adv)
        if cfg.value_scaler_update == "values_and_returns":
            # skrl order: the value scaler absorbs the values, then the returns.
            values_n = self._scale_values(roll.values)
            returns_n = self._scale_values(returns)
        else:
            # The targets' statistics only: the critic's own predictions never
            # move the scale they are read back through.
            returns_n = self._scale_values(returns)
            values_n = self._scale_values(roll.values, update=False)
        seq = self._sequences
        return Batch(obs=seq(roll.obs), state=seq(roll.state)[0], dones=seq(roll.dones), actions=seq(roll.actions),
                     log_prob=seq(roll.log_prob), values=seq(values_n), returns=seq(returns_n),
                     advantages=seq(adv))

    def update(self, roll: Rollout, last_obs: torch.Tensor, last_state: torch.Tensor) -> dict[str, torch.Tensor]:
        """One PPO update on a rollout: ``learning_epochs`` passes over it in
        ``mini_batches`` minibatches, contiguous slices or, with ``ppo.shuffle``,
        a fresh per-member permutation each epoch (:meth:`_minibatches`).
        Returns per-member metrics, each [K]."""
        cfg = self.cfg
        batch = self.batch(roll, last_obs, last_state)
        n_samples = batch.obs.shape[2]  # a multiple of mini_batches (runners.validation.check_spec)
        bs = n_samples // cfg.mini_batches
        # entropy: reported to on_update (live curves), not kept in the curve.
        # One [5, K] accumulator: the four sums, then the current epoch's KL.
        sums = torch.zeros(len(UPDATE_STATS) + 1, self.model.members, device=self.device)
        # skrl: in the first epoch the observation scaler absorbs each minibatch
        # just before that minibatch is scaled and used (a generator, so each
        # absorb follows the previous minibatch's step) ...
        self._epoch((self._absorb_obs(mb) for mb in self._minibatches(batch, bs)), bs, sums)
        # ... after which it is fixed: the whole rollout is scaled once.
        scaled = batch._replace(obs=self._normalize_obs(batch.obs))
        for _ in range(cfg.learning_epochs - 1):
            self._epoch(iter(self._minibatches(scaled, bs)), bs, sums)
        self._check_params()
        n_steps = cfg.learning_epochs * cfg.mini_batches
        out = dict(zip(UPDATE_STATS, (sums[:len(UPDATE_STATS)] / n_steps).unbind(0)))
        out["lr"] = self.opt.lr.clone()
        return out

    def _absorb_obs(self, mb: Batch) -> Batch:
        """The observation scaler absorbs the minibatch's raw observations; returns it scaled."""
        k = self.model.members
        self.obs_scaler.update(mb.obs.transpose(0, 1).reshape(k, -1, mb.obs.shape[-1]))
        return mb._replace(obs=self._normalize_obs(mb.obs))

    def _epoch(self, minibatches: Iterable[Batch], bs: int, sums: torch.Tensor) -> None:
        """One optimizer step per minibatch (scaled observations, ``bs``
        sequences), then the KL-adaptive learning-rate step on the epoch's mean
        KL. Adds each step's losses (:data:`UPDATE_STATS`) to ``sums[:4]`` and
        the KL again to ``sums[4]``, the epoch's own (zeroed here); sums: [5, K]."""
        cfg = self.cfg
        k = self.model.members
        budget = cfg.chunk_samples or (8192 if torch.device(self.device).type == "cpu" else 0)
        chunk = max(1, budget // (k * cfg.bptt)) if budget > 0 else bs
        epoch_kl = sums[len(UPDATE_STATS)]
        epoch_kl.zero_()
        for mb in minibatches:
            self.opt.zero_grad()
            # Gradient accumulation over chunks of the minibatch: the same
            # gradient (chunk means weighted by their share), a working set
            # that stays in cache when many members are stacked on a CPU.
            for c0 in range(0, bs, chunk):
                part = mb.samples(slice(c0, c0 + chunk))
                share = part.obs.shape[2] / bs
                losses = self.loss(part)
                total = losses["policy_loss"] + cfg.value_loss_scale * losses["value_loss"]
                if cfg.entropy_scale != 0:
                    # (with scale 0 the term adds 0 * finite entropy to the loss and -0.0 to
                    # log_std's gradient, which leaves every value as it is: skipped)
                    total = total - cfg.entropy_scale * losses["entropy"]
                total = _weighted(share, total)
                finite = torch.isfinite(total.detach())
                if not bool(finite.all()):  # else masking would change no value, forward or backward
                    self._diverge(~finite & self.active, "non-finite loss")
                    total = torch.where(finite, total, torch.zeros_like(total))
                total.sum().backward()
                with torch.no_grad():  # every statistic in one op: [5, K]
                    sums += _weighted(share, torch.stack([losses[key] for key in (*UPDATE_STATS, "kl")]))
            if cfg.grad_norm_clip > 0:
                self.opt.clip_grad_norm(cfg.grad_norm_clip)
            self.opt.step(self.active)
        self.opt.lr = kl_adaptive(self.opt.lr, epoch_kl / cfg.mini_batches, cfg.kl_target, cfg.lr_min, cfg.lr_max)

    @staticmethod
    def _lr_scale(model: MemberModel, cfg: PPOConfig) -> list[float]:
        """Per parameter of ``model``: critic_learning_rate / learning_rate on the
        critic's own parameters, 1 elsewhere."""
        params = list(model.parameters())
        if not cfg.critic_learning_rate:
            return [1.0] * len(params)
        own = {id(p) for p in model.critic_parameters()}  # a critic of its own (check_spec)
        ratio = cfg.critic_learning_rate / cfg.learning_rate
        return [ratio if id(p) in own else 1.0 for p in params]

    def _minibatches(self, batch: Batch, bs: int) -> list[Batch]:
        """One epoch's minibatches of ``bs`` sequences: contiguous slices, or
        with ``cfg.shuffle`` a fresh per-member permutation of the sequences."""
        n = self.cfg.mini_batches
        if not self.cfg.shuffle:
            return [batch.samples(slice(b * bs, (b + 1) * bs)) for b in range(n)]
        perm = torch.stack([torch.randperm(n * bs, generator=g) for g in self.shuffle_gens]).to(batch.obs.device)
        return [batch.take(perm[:, b * bs:(b + 1) * bs]) for b in range(n)]

    def _normalize_obs(self, obs: torch.Tensor) -> torch.Tensor:
        """[L, K, B, obs_dim] raw -> scaled with the current statistics."""
        return self.obs_scaler.normalize(obs.transpose(0, 1)).transpose(0, 1)

    def _scale_values(self, v: torch.Tensor, update: bool = True) -> torch.Tensor:
        """[T, K, N] denormalised -> normalised, after the scaler absorbs them (if ``update``)."""
        if update:
            per_member = v.permute(1, 0, 2).reshape(v.shape[1], -1, 1)   # [K, T*N, 1]
            self.value_scaler.update(per_member)
        return self.value_scaler.normalize(v.permute(1, 0, 2).unsqueeze(-1)).squeeze(-1).permute(1, 0, 2)

    def _loss(self, mb: Batch) -> dict[str, torch.Tensor]:
        """Losses per member [K] over a minibatch of sequences [L, K, b, ...]
        whose observations are scaled: the clipped surrogate, the (clipped)
        value loss, the approximate KL and the entropy."""
        cfg = self.cfg
        means, preds = [], []
        state = mb.state
        steps = mb.obs.shape[0]
        for step in range(steps):
            more = step + 1 < steps
            mean, value, state = self.model(mb.obs[step], state, need_state=more)
            if more:
                state = state * (~mb.dones[step]).unsqueeze(-1).to(state.dtype)
            means.append(mean)
            preds.append(value)
        # [L, K, b, A], [L, K, b]; bptt = 1 needs no copy
        mean, pred = ((means[0][None], preds[0][None]) if len(means) == 1
                      else (torch.stack(means), torch.stack(preds)))
        ls = self.log_std()
        entropy = (0.5 + HALF_LOG_2PI + ls).sum(-1)
        if cfg.fused_loss:
            policy_loss, value_loss, kl = clipped_loss(mean, pred, ls, mb.actions, mb.log_prob, mb.advantages,
                                                       mb.values, mb.returns, cfg.ratio_clip, cfg.value_clip)
            return {"policy_loss": policy_loss, "value_loss": value_loss, "kl": kl, "entropy": entropy}
        if steps == 1:  # [1, K, b, A]: K where the rollout's log-prob has it, no transposes needed
            logp = gaussian_log_prob(mb.actions, mean, ls, member_dim=1)
        else:  # member-major, as log_std's gradient sums over (L, b) in that order
            logp = gaussian_log_prob(mb.actions.transpose(0, 1), mean.transpose(0, 1), ls).transpose(0, 1)
        log_ratio = logp - mb.log_prob
        ratio = torch.exp(log_ratio)
        dims = (0, 2)
        with torch.no_grad():
            kl = ((ratio - 1) - log_ratio).mean(dims)
        surrogate = mb.advantages * ratio
        clipped = mb.advantages * ratio.clamp(1 - cfg.ratio_clip, 1 + cfg.ratio_clip)
        policy_loss = -torch.min(surrogate, clipped).mean(dims)
        if cfg.value_clip > 0:
            pred = mb.values + (pred - mb.values).clamp(-cfg.value_clip, cfg.value_clip)
        value_loss = ((mb.returns - pred) ** 2).mean(dims)
        return {"policy_loss": policy_loss, "value_loss": value_loss, "kl": kl, "entropy": entropy}

    def _diverge(self, mask: torch.Tensor, reason: str) -> None:
        if bool(mask.any()):
            for k in torch.nonzero(mask).flatten().tolist():
                self.reasons[k] = self.reasons[k] or reason
            self.active &= ~mask

    @torch.no_grad()
    def _check_params(self) -> None:
        finite = torch.stack([torch.isfinite(p).all(dim=tuple(range(1, p.dim()))) for p in self.model.parameters()])
        self._diverge(~finite.all(0) & self.active, "non-finite parameters")

    # -- evaluation -------------------------------------------------------
    @torch.no_grad()
    def evaluate(self, env, counter=None) -> torch.Tensor:
        """Deterministic policy (action = mean), one full episode in every env.

        Returns the mean raw episode return per member, [K]. ``counter`` (an
        attached ``runners.inference_cost.InferenceCounter``) is told before each
        step which envs are still in their first episode, the steps it counts.
        """
        obs = env.reset()
        state = self.model.initial_state(env.envs, self.device)
        total = torch.zeros(env.members, env.envs, device=self.device)
        running = torch.ones(env.members, env.envs, dtype=torch.bool, device=self.device)
        for _ in range(env.max_episode_steps):
            if counter is not None:
                counter.step(running)
            mean, _, state = self.policy(obs, state)
            obs, reward, terminated, truncated = env.step(mean)
            total += reward * running
            running &= ~(terminated | truncated)
            if not bool(running.any()):
                break
        return total.mean(1)


CURVE_KEYS = ("update", "episode_return", "episode_length", "policy_loss", "value_loss", "kl", "lr", "sps")
"""The learning curve's series: per update, one value per member."""


def train(agent: PPO, env, on_update: Callable[[int, dict], None] | None = None,
          best: BestCheckpoint | None = None, resume: MidRunCheckpoints | None = None) -> dict[str, list]:
    """Train for ``cfg.updates`` updates. Returns the curve: per-update lists of
    per-member values, each entry a list of length K. ``best``, if given,
    follows skrl's best-checkpoint rule over the run. ``resume``, if given,
    continues from its newest mid-run checkpoint and writes new ones as they
    fall due; the result is bit for bit the uninterrupted run's."""
    cfg = agent.cfg
    obs = env.reset()
    state = agent.model.initial_state(env.envs, agent.device)
    k = env.members
    tracker = EpisodeTracker(torch.zeros(k, env.envs, device=agent.device),
                             torch.zeros(k, env.envs, device=agent.device), keep_finished=best is not None)
    curve: dict[str, list] = {key: [] for key in CURVE_KEYS}
    start = 0
    saved = resume.load() if resume is not None else None
    if saved is not None:
        start, obs, state = _restore(saved, agent, env, tracker, best, curve)
    agent.count_spikes = on_update is not None
    for u in range(start, cfg.updates):
        t0 = time.perf_counter()
        roll, obs, state = agent.collect(env, obs, state, tracker)
        metrics = agent.update(roll, obs, state)
        ep_ret, ep_len = tracker.flush()
        if best is not None:
            best.observe(*tracker.take_finished(), update=u + 1, snapshot=agent.state_dicts,
                         active=agent.active.cpu().numpy())
        metrics.update(episode_return=ep_ret, episode_length=ep_len)
        dt = time.perf_counter() - t0
        row = {key: v.tolist() for key, v in metrics.items()}
        row["update"] = [u + 1] * k
        row["sps"] = [cfg.rollouts * env.envs * k / dt] * k
        if agent.spike_rates is not None:  # for the trackers only: the curve keeps CURVE_KEYS
            for layer, rates in enumerate(agent.spike_rates.T.tolist(), start=1):
                row[f"spike_rate_{layer}"] = rates
        for key in curve:
            curve[key].append(row[key])
        if on_update is not None:
            on_update(u + 1, row)
        if not bool(agent.active.any()):
            break
        # the last update is saved only for a held requeue signal: the rerun then just evaluates
        if resume is not None and (u + 1 < cfg.updates or resume.held is not None) and resume.due(u + 1):
            if env.resumable:
                resume.save(u + 1, {"agent": agent.training_state(), "env": env.state_dict(),
                                    "obs": obs.clone(), "state": state.clone(),
                                    "tracker": {"ret": tracker.ret.clone(), "length": tracker.length.clone()},
                                    "best": best.state_dict() if best is not None else None, "curve": curve})
            resume.pass_on()  # a held signal goes to its handler now (submitit: requeue and exit)
    if resume is not None:
        resume.undefer()
    return curve


def _restore(saved: dict, agent: PPO, env, tracker: EpisodeTracker, best: BestCheckpoint | None,
             curve: dict[str, list]) -> tuple[int, torch.Tensor, torch.Tensor]:
    """Load a mid-run checkpoint into a freshly built job; (update, obs, state) to go on from."""
    if (saved["best"] is None) != (best is None) or set(saved["curve"]) != set(curve):
        raise CheckpointError("the mid-run checkpoint was written with other settings than this job's")
    agent.load_training_state(saved["agent"])
    env.load_state_dict(saved["env"])
    tracker.ret = saved["tracker"]["ret"].to(tracker.ret.device).clone()
    tracker.length = saved["tracker"]["length"].to(tracker.length.device).clone()
    if best is not None:
        best.load_state_dict(saved["best"])
    for key in curve:
        curve[key].extend(saved["curve"][key])
    return int(saved["update"]), saved["obs"].to(agent.device), saved["state"].to(agent.device)
