"""Actor-critic networks with a leading member dimension (docs/networks.md).

Every parameter is stacked over K members (one per seed): a weight is
``[K, in, out]``, a bias ``[K, 1, out]``, and inputs are ``[K, B, in]``, so one
batched matmul serves all members while their parameters, gradients and
optimizer states stay separate.

All models share one interface, so PPO never asks which kind it has:

    mean, value, new_state = model(obs, state, need_state=True)
        obs:   [K, B, obs_dim]   (already scaled)
        state: [K, B, state_size]  (state_size 0 for stateless models)
        mean:  [K, B, act_dim]; value: [K, B]; new_state like state, or None
        when ``need_state`` is False (a PPO update's last step of a sequence,
        where assembling it would be a wasted [K, B, state_size] copy)

and ``model.log_std`` is the state-independent ``[K, act_dim]`` log-std;
``model.initial_state(B, device)`` the episode-start state. Every model is a
:class:`MemberModel`; :func:`runners.models.build_model` picks one by name.
"""
from __future__ import annotations

import math

import torch
from torch import nn

from . import dense_kernels, fused_layer, lif_kernel
from .spec import SNNConfig
from .surrogates import spike


class StackedLinear(nn.Module):
    """K independent affine maps. x: [K, B, in] -> [K, B, out].

    Initialised like ``torch.nn.Linear`` (U(-1/sqrt(in), 1/sqrt(in)) for weight
    and bias), member k from its own generator.
    """

    def __init__(self, members: int, n_in: int, n_out: int, gens: list[torch.Generator]):
        super().__init__()
        bound = 1.0 / math.sqrt(n_in)
        w = torch.empty(members, n_in, n_out)
        b = torch.empty(members, 1, n_out)
        for k, g in enumerate(gens):
            # Transposed draw so member k's weight equals nn.Linear's [out, in] layout.
            w[k] = torch.empty(n_out, n_in).uniform_(-bound, bound, generator=g).T
            b[k, 0].uniform_(-bound, bound, generator=g)
        self.weight = nn.Parameter(w)
        self.bias = nn.Parameter(b)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias, x, self.weight)


class LIF(nn.Module):
    """Discrete-time leaky integrate-and-fire neurons (docs/networks.md#lif-neurons).

    Hard reset (default, STBP / snnTorch ``reset_mechanism="zero"``):
        v[t] = decay * v[t-1] * (1 - s[t-1]) + I[t]
    Soft reset (paper Eq. 10, snnTorch ``"subtract"``):
        v[t] = decay * v[t-1] - v_thr * s[t-1] + I[t]
    with s[t] = H(v[t] - v_thr) through the surrogate gradient. ``spiking=False``
    gives the non-spiking output neuron v[t] = decay * v[t-1] + I[t].

    The layer keeps only the membrane as state; the previous spike is
    recomputed from it (s[t-1] = H(v[t-1] - v_thr)), with gradient through the
    reset unless ``detach_reset``.
    """

    def __init__(self, cfg: SNNConfig, spiking: bool = True):
        super().__init__()
        self.cfg = cfg
        self.spiking = spiking

    def forward(self, current: torch.Tensor, v_prev: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """current, v_prev: [K, B, n] -> (output, v): spikes (or the membrane if
        non-spiking) and the new membrane, both [K, B, n]."""
        c = self.cfg
        if not self.spiking:
            v = c.decay * v_prev + current
            return v, v
        if self._fusable(v_prev):
            return lif_kernel.lif_tick(current, v_prev, c.decay, c.threshold, c.reset, c.surrogate, c.width)
        s_prev = spike(v_prev - c.threshold, c.surrogate, c.width)
        if c.detach_reset:
            s_prev = s_prev.detach()
        if c.reset == "hard":
            v = c.decay * v_prev * (1 - s_prev) + current
        else:
            v = c.decay * v_prev - c.threshold * s_prev + current
        return spike(v - c.threshold, c.surrogate, c.width), v

    def _fusable(self, v_prev: torch.Tensor) -> bool:
        """The fused kernels compute the same tick when the previous membrane is
        data (no gradient) and the constants are plain numbers; below
        ``MIN_ELEMENTS`` their call overhead outweighs the passes they save."""
        c = self.cfg
        return (c.fused and v_prev.numel() >= lif_kernel.MIN_ELEMENTS and not v_prev.requires_grad
                and not any(torch.is_tensor(x) for x in (c.decay, c.threshold, c.width))
                and lif_kernel.available(v_prev.device.type))


def check_topology(topology: list[int]) -> list[int]:
    """The hidden widths as ints; ValueError unless a non-empty list of widths >= 1."""
    if not topology or any(int(w) < 1 for w in topology):
        raise ValueError(f"topology must be a non-empty list of positive widths, got {topology}")
    return [int(w) for w in topology]


class MemberModel(nn.Module):
    """A model whose every parameter carries the leading member dimension K."""

    members: int
    state_size: int = 0

    def n_params(self) -> int:
        """Every parameter's entries, per member (docs/paper-settings.md#parameter-count: weights and biases, plus log-std or decays)."""
        return sum(p[0].numel() for p in self.parameters())

    def initial_state(self, batch: int, device) -> torch.Tensor:
        """[K, batch, state_size] zeros: the state at the start of an episode."""
        return torch.zeros(self.members, batch, self.state_size, device=device)


class ActorCritic(MemberModel):
    """Shared trunk, actor-mean head, critic head, state-independent log-std.

    ``compiled_elu`` and ``reordered_head_grad`` choose the faster kernels of
    runners/dense_kernels.py (``ppo.compiled_elu``, ``ppo.reordered_head_grad``),
    ``fused_layer`` the one-kernel single-layer nets of runners/fused_layer.py
    (``ppo.fused_layer``); all default to the paths every recorded run used.
    """

    compiled_elu: bool = False
    reordered_head_grad: bool = False
    fused_layer: bool = False

    def __init__(self, members: int, obs_dim: int, act_dim: int, topology: list[int],
                 gens: list[torch.Generator]):
        super().__init__()
        self.members, self.obs_dim, self.act_dim = members, obs_dim, act_dim
        self.topology = check_topology(topology)
        sizes = [obs_dim, *self.topology]
        self.trunk = nn.ModuleList(StackedLinear(members, a, b, gens) for a, b in zip(sizes[:-1], sizes[1:]))
        self.actor = StackedLinear(members, sizes[-1], act_dim, gens)
        self.critic = StackedLinear(members, sizes[-1], 1, gens)
        self.log_std = nn.Parameter(torch.zeros(members, act_dim))

    def choose_kernels(self, ppo) -> None:
        """Its kernel choices from the PPO settings ``ppo`` (a ``PPOConfig``):
        ``compiled_elu``, ``reordered_head_grad`` and ``fused_layer``."""
        self.compiled_elu, self.reordered_head_grad = ppo.compiled_elu, ppo.reordered_head_grad
        self.fused_layer = ppo.fused_layer

    def heads(self, x: torch.Tensor) -> torch.Tensor:
        """Actor mean and critic value of the last hidden layer in one matmul.

        x: [K, B, H] -> [K, B, A + 1]: columns :A the actor head, column A the
        critic head (the two weights side by side; one product and one
        input-gradient product instead of two each).
        """
        weight, bias = self.head_params()
        return dense_kernels.affine(bias, x, weight, reordered=self.reordered_head_grad)

    def head_params(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The heads side by side: weight [K, H, A + 1], bias [K, 1, A + 1]."""
        return (torch.cat([self.actor.weight, self.critic.weight], dim=-1),
                torch.cat([self.actor.bias, self.critic.bias], dim=-1))


class ANN(ActorCritic):
    """Linear + ELU hidden layers, linear heads. Carries no state."""

    def forward(self, obs: torch.Tensor, state: torch.Tensor, need_state: bool = True):
        fused = self.fused_layer and fused_layer.takes_heads(obs.device)
        if fused and fused_layer.takes(self.obs_dim, len(self.trunk), obs.device):
            out = fused_layer.layer(obs, self.trunk[0].weight, self.trunk[0].bias, *self.head_params())
            return out[..., :self.act_dim], out[..., self.act_dim], state if need_state else None
        x = obs
        for layer in self.trunk[:-1]:
            # In place on the fresh affine output: no second [K, B, H] buffer,
            # and autograd takes the ELU gradient from its output.
            x = fused_layer.elu(layer(x)) if fused else dense_kernels.elu(layer(x), compiled=self.compiled_elu)
        z = self.trunk[-1](x)
        out = fused_layer.heads(z, *self.head_params()) if fused else self.heads(
            dense_kernels.elu(z, compiled=self.compiled_elu))
        return out[..., :self.act_dim], out[..., self.act_dim], state if need_state else None


class SNN(ActorCritic):
    """Linear + LIF hidden layers, Linear + non-spiking LIF heads.

    The (scaled) observation enters as the input current of the first layer.
    State: the membranes of every layer, concatenated in the order
    trunk..., actor head, critic head: state_size = sum(topology) + act_dim + 1
    (the two heads' membranes adjacent, so they integrate as one readout).
    With ``ticks`` > 1 the same observation is presented for that many ticks
    and the heads' membranes after the last tick are the outputs.
    """

    def __init__(self, members, obs_dim, act_dim, topology, gens, cfg: SNNConfig):
        super().__init__(members, obs_dim, act_dim, topology, gens)
        self.cfg = cfg
        self.lif = LIF(cfg, spiking=True)
        self.readout = LIF(cfg, spiking=False)
        self.splits = [*self.topology, act_dim + 1]
        self.state_size = sum(self.splits)
        self.spike_sums: torch.Tensor | None = None
        """While counting (:meth:`count_spikes`): [K, layers], the sum over
        ticks of each hidden layer's mean spike per neuron (read, never
        changed, so training is the same with or without it)."""
        self.spike_ticks = 0

    def count_spikes(self) -> None:
        """Count the hidden layers' spikes in the forward passes from now on
        (the rollout's: :meth:`take_spike_rates` ends it)."""
        w = self.trunk[0].weight
        self.spike_sums = torch.zeros(w.shape[0], len(self.trunk), device=w.device)
        self.spike_ticks = 0

    def take_spike_rates(self) -> torch.Tensor:
        """[K, layers]: spikes per neuron per tick of each hidden layer since
        :meth:`count_spikes` (averaged over the envs), and stop counting."""
        rates = self.spike_sums / max(self.spike_ticks, 1)
        self.spike_sums = None
        return rates

    def forward(self, obs: torch.Tensor, state: torch.Tensor, need_state: bool = True):
        vs = list(torch.split(state, self.splits, dim=-1))
        n = len(self.trunk)
        if self._fused_tick(vs[n - 1], need_state):
            # The last hidden layer's tick and the heads' current in the kernel:
            # from the observation for one layer on few inputs, else from the
            # input current the layers before it give.
            x = obs
            for i, layer in enumerate(self.trunk[:-1]):
                x, vs[i] = self.lif(layer(x), vs[i])
                self._count(i, x)
            whole = fused_layer.takes(self.obs_dim, n, obs.device)
            w1, b1 = (self.trunk[0].weight, self.trunk[0].bias) if whole else (None, None)
            counting, v_last = self.spike_sums is not None, vs[n - 1]
            current, vs[n - 1], spikes = fused_layer.snn_layer(
                x if whole else self.trunk[-1](x), w1, b1, *self.head_params(), v_last, self.cfg,
                need_state=need_state, count=counting)
            if counting:
                self.spike_sums[:, n - 1] += spikes / v_last[0].numel()
                self.spike_ticks += 1
            out, vs[n] = self.readout(current, vs[n])
            return out[..., :self.act_dim], out[..., self.act_dim], torch.cat(vs, dim=-1) if need_state else None
        for _ in range(self.cfg.ticks):
            x = obs
            for i, layer in enumerate(self.trunk):
                x, vs[i] = self.lif(layer(x), vs[i])
                self._count(i, x)
            if self.spike_sums is not None:
                self.spike_ticks += 1
            out, vs[n] = self.readout(self.heads(x), vs[n])
        return out[..., :self.act_dim], out[..., self.act_dim], torch.cat(vs, dim=-1) if need_state else None

    def _count(self, i: int, spikes: torch.Tensor) -> None:
        """While counting, add hidden layer i's mean spike per neuron of this tick."""
        if self.spike_sums is not None:
            self.spike_sums[:, i] += spikes.detach().mean(dim=(-2, -1))

    def _fused_tick(self, v_last: torch.Tensor, need_state: bool) -> bool:
        """Whether ``ppo.fused_layer`` computes the last hidden layer's tick and
        the heads' current: a CPU run, settings the kernel has, and no gradient
        through the membranes (a rollout step, or an update step whose new
        state is not used)."""
        return (self.fused_layer and fused_layer.takes_heads(v_last.device)
                and fused_layer.snn_supported(self.cfg) and not v_last.requires_grad
                and not (need_state and torch.is_grad_enabled()))
