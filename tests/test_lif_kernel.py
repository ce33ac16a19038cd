"""The fused LIF tick (runners/lif_kernel.py) against the unfused operations
of networks.LIF: same spikes, membranes and input gradients, bit for bit."""
from __future__ import annotations

import dataclasses

import pytest
import torch

from runners import lif_kernel
from runners.networks import LIF, SNN
from runners.rng import member_generators
from runners.spec import SNNConfig
from runners.surrogates import SURROGATES

pytestmark = pytest.mark.skipif(not lif_kernel.available("cpu"), reason="torch.compile has no working compiler here")


def _tick(cfg: SNNConfig, current: torch.Tensor, v_prev: torch.Tensor, use_state: bool):
    current = current.clone().requires_grad_()
    s, v = LIF(cfg)(current, v_prev)
    g = torch.Generator().manual_seed(1)
    loss = (s * torch.randn(s.shape, generator=g)).sum()
    if use_state:
        loss = loss + (v * torch.randn(v.shape, generator=g)).sum()
    loss.backward()
    return s.detach(), v.detach(), current.grad


@pytest.mark.parametrize("surrogate", list(SURROGATES))
@pytest.mark.parametrize("reset", ["hard", "soft"])
@pytest.mark.parametrize("use_state", [False, True])
def test_fused_tick_equals_unfused_bit_for_bit(surrogate, reset, use_state):
    g = torch.Generator().manual_seed(0)
    # Membranes straddling the threshold, so spikes, resets and every surrogate's window are hit.
    current = torch.randn(3, 700, 33, generator=g)   # above lif_kernel.MIN_ELEMENTS
    v_prev = torch.randn(3, 700, 33, generator=g) * 0.8 + 0.4
    base = SNNConfig(surrogate=surrogate, reset=reset, width=0.7, decay=0.3)
    fused = _tick(base, current, v_prev, use_state)
    plain = _tick(dataclasses.replace(base, fused=False), current, v_prev, use_state)
    assert fused[0].sum() > 0 and (fused[0] == 0).any()
    for a, b in zip(fused, plain):
        assert torch.equal(a, b)


def test_snn_update_gradients_equal_with_and_without_fusion(monkeypatch):
    """A whole SNN forward/backward as PPO's update runs it (stored state, bptt 1)."""
    calls = []
    tick = lif_kernel.lif_tick
    monkeypatch.setattr(lif_kernel, "lif_tick", lambda *a: calls.append(1) or tick(*a))
    grads = []
    for fused in (True, False):
        cfg = SNNConfig(fused=fused)
        model = SNN(2, 4, 1, [64, 64], member_generators([0, 1], "cpu", salt=2), cfg)
        obs = torch.randn(2, 1024, 4, generator=torch.Generator().manual_seed(3))
        state = torch.rand(2, 1024, model.state_size, generator=torch.Generator().manual_seed(4))
        mean, value, _ = model(obs, state)
        (mean.square().sum() + value.sum()).backward()
        grads.append([p.grad.clone() for p in model.parameters() if p.grad is not None])
    assert len(calls) == 2  # both hidden layers took the fused path, once
    for a, b in zip(*grads):
        assert torch.equal(a, b)


def test_gradient_through_the_previous_membrane_uses_the_unfused_path():
    """With v_prev carrying gradient (bptt > 1, tracking) the reset's gradient
    matters, and LIF must not take the fused path (which has none)."""
    v_prev = torch.full((1, 2, 3), 0.6, requires_grad=True)
    s, v = LIF(SNNConfig())(torch.zeros(1, 2, 3), v_prev)
    v.sum().backward()
    # hard reset: d v / d v_prev = decay * (1 - s_prev) - decay * v_prev * h(v_prev - thr)
    expected = 0.2 * (1 - 1) - 0.2 * 0.6 * SURROGATES["rectangular"](torch.tensor(0.1), 0.5)
    assert torch.allclose(v_prev.grad, torch.full_like(v_prev, float(expected)))
