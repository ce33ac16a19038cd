"""The faster dense-layer paths (runners/dense_kernels.py) against the paths
every recorded run used: the reordered head gradient bit for bit where the
docs say so (one action) and to float32 rounding elsewhere; the compiled ELU
within one float32 ulp of 1; the defaults untouched."""
from __future__ import annotations

import pytest
import torch

from runners import RunSpec, dense_kernels, lif_kernel
from runners.networks import ANN, SNN
from runners.rl import build_agent
from runners.rng import member_generators
from runners.spec import SNNConfig

GRID_WIDTHS = [2, 4, 8, 16, 32, 64, 128, 256, 512, 1024, 2048]


def _grads(model, obs, state, weights):
    mean, value, _ = model(obs, state)
    model.zero_grad()
    (mean * weights[..., :-1]).sum().add((value * weights[..., -1]).sum()).backward()
    return [p.grad.clone() for p in model.parameters() if p.grad is not None]


def _model(net: str, topology, act_dim: int, members: int = 1, **kernels):
    gens = member_generators(list(range(members)), "cpu", salt=2)
    model = ANN(members, 4, act_dim, topology, gens) if net == "ann" else \
        SNN(members, 4, act_dim, topology, gens, SNNConfig())
    for key, value in kernels.items():
        setattr(model, key, value)
    return model


def _inputs(model, batch: int, act_dim: int):
    g = torch.Generator().manual_seed(5)
    obs = torch.randn(model.members, batch, 4, generator=g)
    state = torch.rand(model.members, batch, model.state_size, generator=g)
    weights = torch.randn(model.members, batch, act_dim + 1, generator=g)
    return obs, state, weights


@pytest.mark.parametrize("width", GRID_WIDTHS)
def test_reordered_head_grad_is_bit_identical_for_one_action(width):
    """Every Cartpole grid width, the update's chunk of 8192 samples, K = 1 and 3:
    the head's product (A + 1 = 2 columns) gives the same bits both ways."""
    g = torch.Generator().manual_seed(width)
    for members in (1, 3):
        x = torch.randn(members, 8192, width, generator=g)
        grad = torch.randn(members, 8192, 2, generator=g)
        assert torch.equal(x.transpose(1, 2).bmm(grad), grad.transpose(1, 2).bmm(x).transpose(1, 2))


@pytest.mark.parametrize("net", ["ann", "snn"])
@pytest.mark.parametrize("topology", [[2048], [64, 64]])
def test_reordered_head_grad_whole_model_cartpole(net, topology):
    """All parameter gradients of a Cartpole-shaped model, bit for bit."""
    old = _model(net, topology, 1)
    new = _model(net, topology, 1, reordered_head_grad=True)
    new.load_state_dict(old.state_dict())
    inputs = _inputs(old, 8192, 1)
    for a, b in zip(_grads(old, *inputs), _grads(new, *inputs)):
        assert torch.equal(a, b)


def test_reordered_head_grad_ant_shape_within_rounding():
    """The Ant head (8 actions + critic): the same gradient to float32 rounding
    (summation order may differ), hence a setting that defaults to off."""
    old = _model("ann", [256, 256], 8, members=2)
    new = _model("ann", [256, 256], 8, members=2, reordered_head_grad=True)
    new.load_state_dict(old.state_dict())
    inputs = _inputs(old, 4096, 8)
    for a, b in zip(_grads(old, *inputs), _grads(new, *inputs)):
        # Sums of 4096 float32 terms in another order: an error relative to the
        # gradient's scale, not to each (possibly cancelled) entry.
        assert (a - b).abs().max() <= 1e-5 * a.abs().max()


def test_defaults_are_the_recorded_paths():
    """With default settings an ANN is ATen's in-place ELU and baddbmm, bit for bit."""
    spec = RunSpec(task="cartpole", net="ann", topology=[32, 32], member_seeds=[0])
    agent = build_agent(spec, 4, 1, torch.device("cpu"))
    model = agent.model
    assert not model.compiled_elu and not model.reordered_head_grad and not model.fused_layer
    obs = torch.randn(1, 256, 4, generator=torch.Generator().manual_seed(1))
    x = obs
    for layer in model.trunk:
        x = torch.nn.functional.elu(torch.baddbmm(layer.bias, x, layer.weight))
    out = torch.baddbmm(torch.cat([model.actor.bias, model.critic.bias], -1), x,
                        torch.cat([model.actor.weight, model.critic.weight], -1))
    mean, value, _ = model(obs, model.initial_state(256, "cpu"))
    assert torch.equal(mean, out[..., :1]) and torch.equal(value, out[..., 1])


def test_settings_reach_the_model():
    spec = RunSpec.from_dict({"task": "cartpole", "net": "snn", "topology": [8], "member_seeds": [0],
                              "ppo": {"compiled_elu": True, "reordered_head_grad": True, "fused_layer": True}})
    model = build_agent(spec, 4, 1, torch.device("cpu")).model
    assert model.compiled_elu and model.reordered_head_grad and model.fused_layer


@pytest.mark.skipif(not lif_kernel.available("cpu"), reason="torch.compile has no working compiler here")
def test_compiled_elu_within_one_ulp_of_one_and_same_backward_formula():
    g = torch.Generator().manual_seed(0)
    x = (torch.randn(2, 4096, 33, generator=g) * 3).requires_grad_()
    ref = torch.nn.functional.elu(x.detach())
    out = dense_kernels.elu(x * 1, compiled=True)  # in place, on a fresh intermediate as in the model
    # exp(x) - 1 in float32: off by at most one ulp of 1 (absolute), most entries exact.
    diff = (out.detach() - ref).abs()
    assert diff.max() <= torch.finfo(torch.float32).eps and (diff == 0).float().mean() > 0.5
    assert torch.equal(out.detach()[x.detach() > 0], x.detach()[x.detach() > 0])
    assert out.grad_fn is not None and out.data_ptr() != x.data_ptr()
    grad = torch.randn(out.shape, generator=g)
    out.backward(grad)
    # ATen's in-place ELU backward, from the compiled output: grad * (out + 1) below 0.
    expected = torch.where(out.detach() > 0, grad, grad * (out.detach() + 1))
    assert torch.equal(x.grad, expected)


@pytest.mark.skipif(not lif_kernel.available("cpu"), reason="torch.compile has no working compiler here")
def test_compiled_elu_model_gradients_close():
    old = _model("ann", [256, 256], 1)
    new = _model("ann", [256, 256], 1, compiled_elu=True)
    new.load_state_dict(old.state_dict())
    inputs = _inputs(old, 4096, 1)
    for a, b in zip(_grads(old, *inputs), _grads(new, *inputs)):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)
