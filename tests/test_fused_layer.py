"""The one-kernel layers (runners/fused_layer.py, ``ppo.fused_layer``).

ANN: against a float64 peer (torch autograd in double precision), as close
as ATen's own float32 path, for the Cartpole grid's shapes, stacked members
and widths that are not a multiple of the kernel's 8 lanes. SNN: against the
unfused LIF model (ATen, float32), the same spikes and the gradient to float32
rounding, both resets and both surrogates it has, the membrane as a slice of
the state. Deeper nets and many inputs: the heads kernel (the last layer's
activation and the heads from a given pre-activation) likewise. Both: the same bits at two ISA levels; a clear error without a
compiler; real runs with the setting."""
from __future__ import annotations

import platform

import pytest
import torch

from runners import RunSpec, fused_layer
from runners.networks import ANN, SNN
from runners.rng import member_generators
from runners.spec import SNNConfig
from runners.rl import build_agent, train
from tests.test_dense_kernels import _grads, _inputs, _model


needs_cc = pytest.mark.skipif(not fused_layer.available(), reason="no C compiler builds the kernel here")


def _problem(k, b, d, h, o, seed=0):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(k, b, d, generator=g)
    params = [torch.randn(k, d, h, generator=g) / d ** 0.5, torch.randn(k, 1, h, generator=g) * 0.3,
              torch.randn(k, h, o, generator=g) / h ** 0.5, torch.randn(k, 1, o, generator=g) * 0.3]
    return x, params, torch.randn(k, b, o, generator=g)


def _aten(x, w1, b1, w2, b2):
    return torch.baddbmm(b2, torch.nn.functional.elu(torch.baddbmm(b1, x, w1)), w2)


def _run(fn, x, params, grad, dtype):
    leaves = [p.detach().to(dtype, copy=True).requires_grad_() for p in params]
    out = fn(x.to(dtype), *leaves)
    out.backward(grad.to(dtype))
    return [out.detach(), *(p.grad for p in leaves)]


@needs_cc
@pytest.mark.parametrize("shape", [(1, 8192, 4, 2048, 2), (3, 1000, 4, 100, 2), (2, 513, 4, 6, 2),
                                   (1, 4096, 60, 256, 9)])
def test_forward_and_gradients_as_close_to_float64_as_atens_float32(shape):
    """Every output and weight gradient, over the Cartpole shapes (4 inputs, one
    action + value), an Ant-like one, 1-3 members and ragged widths: the kernel's
    error against the float64 result is at most a few times ATen float32's, and
    small against the tensor's scale."""
    x, params, grad = _problem(*shape)
    exact = _run(_aten, x, params, grad, torch.float64)
    ours = _run(fused_layer.layer, x, params, grad, torch.float32)
    aten = _run(_aten, x, params, grad, torch.float32)
    for name, e, f, a in zip(["out", "w1", "b1", "w2", "b2"], exact, ours, aten):
        assert f.shape == e.shape, name
        err_ours, err_aten = (f.double() - e).abs().max().item(), (a.double() - e).abs().max().item()
        scale = e.abs().max().item()
        assert err_ours <= 4 * err_aten + 1e-6 * scale, (name, err_ours, err_aten, scale)
        assert err_ours <= 1e-5 * scale, (name, err_ours, scale)


@needs_cc
def test_repeats_its_own_bits():
    x, params, grad = _problem(2, 2048, 4, 512, 2, seed=3)
    first, second = (_run(fused_layer.layer, x, params, grad, torch.float32) for _ in range(2))
    assert all(torch.equal(a, b) for a, b in zip(first, second))


@needs_cc
@pytest.mark.parametrize("shape", [(1, 21, 4, 16, 2), (2, 19, 60, 24, 9)])
def test_a_rows_output_does_not_depend_on_the_rows_beside_it(shape):
    """The kernel takes rows eight at a time (the whole layer) or its heads
    sums a row at a time (from a given pre-activation); either way each
    row's output is the same bits as the row alone, for the ANN and the SNN,
    at Cartpole's 4 inputs and the Ant's 60 (row counts that leave a partial
    group), and a spike count is the sum of the rows' counts."""
    x, params, _ = _problem(*shape)
    w1, b1, w2, b2 = params
    whole = fused_layer.layer(x, w1, b1, w2, b2)
    alone = torch.cat([fused_layer.layer(x[:, n:n + 1], w1, b1, w2, b2) for n in range(x.shape[1])], dim=1)
    assert torch.equal(whole, alone)
    v = torch.randn(x.shape[0], x.shape[1], w1.shape[-1])
    cfg = SNNConfig()
    current, membrane, _ = fused_layer.snn_layer(x, w1, b1, w2, b2, v, cfg, need_state=True)
    rows = [fused_layer.snn_layer(x[:, n:n + 1], w1, b1, w2, b2, v[:, n:n + 1], cfg, need_state=True)
            for n in range(x.shape[1])]
    assert torch.equal(current, torch.cat([r[0] for r in rows], dim=1))
    assert torch.equal(membrane, torch.cat([r[1] for r in rows], dim=1))
    # the heads kernels, from a given pre-activation (a row at a time by construction)
    z = torch.baddbmm(b1, x, w1)
    rows = range(x.shape[1])
    alone = [fused_layer.heads(z[:, n:n + 1], w2, b2) for n in rows]
    assert torch.equal(fused_layer.heads(z, w2, b2), torch.cat(alone, dim=1))
    current, membrane, count = fused_layer.snn_layer(z, None, None, w2, b2, v, cfg, need_state=True, count=True)
    alone = [fused_layer.snn_layer(z[:, n:n + 1], None, None, w2, b2, v[:, n:n + 1], cfg, need_state=True, count=True)
             for n in rows]
    assert torch.equal(current, torch.cat([r[0] for r in alone], dim=1))
    assert torch.equal(membrane, torch.cat([r[1] for r in alone], dim=1))
    assert torch.equal(count, sum(r[2] for r in alone))


@needs_cc
@pytest.mark.skipif(platform.machine() != "x86_64", reason="compares two x86-64 ISA levels")
def test_the_same_bits_at_baseline_x86_64_and_with_avx2(tmp_path):
    """With contraction off and a fixed reduction order, the vector width the
    compiler maps the lanes to (SSE pairs or AVX2) does not change a bit."""
    base = ["-O3", "-std=c11", "-shared", "-fPIC", "-ffp-contract=off"]
    libs = [str(fused_layer.build(flags=[*base, *march], folder=tmp_path)) for march in ([], ["-march=x86-64-v3"])]
    assert libs[0] != libs[1]
    x, params, grad = _problem(2, 600, 4, 136, 2, seed=4)
    runs = [_run(lambda *a, lib=lib: fused_layer.layer(*a, library=lib), x, params, grad, torch.float32)
            for lib in libs]
    assert all(torch.equal(a, b) for a, b in zip(*runs))
    v_prev = torch.rand(2, 600, 136, generator=torch.Generator().manual_seed(5))
    snn = [_run(lambda x, *p, lib=lib: fused_layer.snn_layer(x, *p, v_prev, SNNConfig(reset="soft"), library=lib)[0],
                x, params, grad, torch.float32) for lib in libs]
    assert all(torch.equal(a, b) for a, b in zip(*snn))


def test_without_a_compiler_the_error_names_the_setting(tmp_path):
    with pytest.raises(RuntimeError, match="ppo.fused_layer needs a C compiler"):
        fused_layer.build(compiler=str(tmp_path / "no-such-cc"), folder=tmp_path)


def test_rejects_an_input_that_needs_a_gradient():
    x, params, _ = _problem(1, 16, 4, 8, 2)
    with pytest.raises(ValueError, match="must not need a gradient"):
        fused_layer.layer(x.requires_grad_(), *params)


def _close(ref, ours, rel=1e-5):
    for a, b in zip(ref, ours):
        assert a.shape == b.shape
        assert a.numel() == 0 or (a - b).abs().max() <= rel * a.abs().max()


@needs_cc
@pytest.mark.parametrize("shape", [(1, 8192, 256, 9), (2, 1000, 100, 2), (3, 513, 6, 9)])
def test_heads_as_close_to_float64_as_atens_float32(shape):
    """The heads kernel from a given pre-activation z (nets with many inputs or
    several layers): its output, dL/dz and the heads' gradients against the
    float64 result, at most a few times ATen float32's error, over the Ant's
    heads (8 actions + value), Cartpole's, members and ragged widths."""
    k, b, h, o = shape
    g = torch.Generator().manual_seed(h)
    z, w2, b2 = torch.randn(k, b, h, generator=g), torch.randn(k, h, o, generator=g) / h ** 0.5, \
        torch.randn(k, 1, o, generator=g)
    grad = torch.randn(k, b, o, generator=g)

    def run(fn, dtype):
        leaves = [t.to(dtype, copy=True).requires_grad_() for t in (z, w2, b2)]
        out = fn(*leaves)
        out.backward(grad.to(dtype))
        return [out.detach(), *(t.grad for t in leaves)]

    def aten(z, w2, b2):
        return torch.baddbmm(b2, torch.nn.functional.elu(z), w2)

    exact, ours, ref = run(aten, torch.float64), run(fused_layer.heads, torch.float32), run(aten, torch.float32)
    for name, e, f, a in zip(["out", "z", "w2", "b2"], exact, ours, ref):
        assert f.shape == e.shape, name
        scale = e.abs().max().item()
        assert (f.double() - e).abs().max() <= max(4 * (a.double() - e).abs().max().item(), 1e-6 * scale), name


@needs_cc
@pytest.mark.parametrize("shape", [(1, 8192, 256), (2, 37, 5), (3, 3, 1)])
def test_hidden_elu_against_float64_and_atens_backward(shape):
    """The hidden layers' ELU (fused_layer.elu, in place): the forward as close
    to float64 as ATen's float32, the same bits as the heads kernel's
    activation; the backward the same bits as ATen's elu_backward from the
    output. Sizes that leave a tail of the 8 lanes, and inputs over the exp's
    whole range (below its clamp at -87 too)."""
    g = torch.Generator().manual_seed(shape[-1])
    z = torch.randn(*shape, generator=g) * 6
    z.view(-1)[:3] = torch.tensor([-100.0, 0.0, -1e-7])[:z.numel()]
    grad = torch.randn(*shape, generator=g)
    exact = torch.nn.functional.elu(z.double())
    leaf = z.clone().requires_grad_()
    ours = fused_layer.elu(leaf * 1.0)  # in place on a fresh intermediate, as the models call it
    (dz,) = torch.autograd.grad(ours, leaf, grad)
    err, err_aten = (ours.double() - exact).abs().max(), (torch.nn.functional.elu(z).double() - exact).abs().max()
    assert err <= max(4 * err_aten, 1e-7)
    assert torch.equal(dz, torch.ops.aten.elu_backward(grad, 1.0, 1, 1, True, ours.detach()))
    with torch.no_grad():
        plain = z.clone()
        assert fused_layer.elu(plain) is plain and torch.equal(plain, ours.detach())
    k, h = z.shape[0], z.shape[-1]
    o = min(h, 9)  # the heads kernel's outputs: unit columns pick the activation's first o units
    flat, pick = z.reshape(k, -1, h), torch.eye(h)[:, :o].expand(k, h, o).contiguous()
    assert torch.equal(fused_layer.heads(flat, pick, torch.zeros(k, 1, o)), fused_layer.elu(flat.clone())[..., :o])
    with pytest.raises(ValueError, match="contiguous"):
        fused_layer.elu(z.transpose(0, -1))


@needs_cc
def test_every_ann_takes_it_whole_or_for_its_heads():
    """A one-layer ANN on few inputs (the whole-layer kernel) and a deeper one
    (its last activation and the heads in the kernel): gradients within float32
    rounding of ATen's path."""
    assert fused_layer.takes(4, 1, "cpu") and not fused_layer.takes(4, 2, "cpu") and fused_layer.takes_heads("cpu")
    for topology in ([2048], [64, 64], [6, 6, 6, 6]):
        old = _model("ann", topology, 1, members=2)
        new = _model("ann", topology, 1, members=2, fused_layer=True)
        new.load_state_dict(old.state_dict())
        inputs = _inputs(old, 8192, 1)
        _close(_grads(old, *inputs), _grads(new, *inputs))


@needs_cc
@pytest.mark.parametrize("topology", [[256], [64, 64, 64, 64]])
def test_many_inputs_take_the_heads_kernel(topology):
    """More inputs than MAX_INPUTS (the Ant's 60, where the whole-layer kernel
    would be slower): ATen's matmul forms the layer, the kernel its activation
    and the heads, for both nets; the rollout's outputs (with the new state)
    and the update's gradients to float32 rounding of the usual path."""
    assert not fused_layer.takes(60, 1, "cpu")
    g = torch.Generator().manual_seed(7)
    obs, weights = torch.randn(1, 512, 60, generator=g), torch.randn(1, 512, 9, generator=g)
    for net in (ANN, SNN):
        old, new = (net(1, 60, 8, topology, member_generators([0], "cpu", salt=2),
                        *([SNNConfig()] if net is SNN else [])) for _ in range(2))
        new.fused_layer = True
        new.load_state_dict(old.state_dict())
        state = torch.rand(1, 512, old.state_size, generator=g) - 0.2
        with torch.no_grad():
            ref, ours = old(obs, state), new(obs, state)
        _close([t for t in ref if t is not None], [t for t in ours if t is not None])
        _close(_snn_grads(old, obs, state, weights), _snn_grads(new, obs, state, weights))


def _snn_grads(model, obs, state, weights):
    """The update's forward (no new state) and every parameter's gradient."""
    mean, value, _ = model(obs, state, need_state=False)
    model.zero_grad()
    (mean * weights[..., :-1]).sum().add((value * weights[..., -1]).sum()).backward()
    return [p.grad.clone() for p in model.parameters() if p.grad is not None]


@needs_cc
@pytest.mark.parametrize("reset,surrogate", [("hard", "rectangular"), ("soft", "polynomial")])
@pytest.mark.parametrize("topology,members", [([2048], 1), ([100], 2), ([6], 3), ([64, 64], 2), ([16, 16, 16, 16], 1)])
def test_snn_tick_against_the_unfused_lif(reset, surrogate, topology, members):
    """One-layer SNNs (the whole-layer kernel) and deeper ones (the last
    layer's tick and the heads in the kernel): the rollout's forward (new
    state, spike rates) and the update's gradient, fused against the unfused
    model on the same state."""
    cfg = {"reset": reset, "surrogate": surrogate}
    old, new = (_model("snn", topology, 1, members=members, **kernels) for kernels in ({}, {"fused_layer": True}))
    old.cfg = new.cfg = old.lif.cfg = new.lif.cfg = old.readout.cfg = new.readout.cfg = SNNConfig(**cfg)
    new.load_state_dict(old.state_dict())
    obs, state, weights = _inputs(old, 8192, 1)
    state = state - 0.2  # some membranes above the threshold (0.5), some below 0
    for m in (old, new):
        m.count_spikes()
    with torch.no_grad():
        ref, ours = old(obs, state), new(obs, state)
    assert torch.equal(old.take_spike_rates(), new.take_spike_rates())
    _close(ref, ours)
    _close(_snn_grads(old, obs, state, weights), _snn_grads(new, obs, state, weights))


@needs_cc
def test_snn_settings_without_a_kernel_run_unfused():
    """A surrogate the kernel does not have (sigmoid) or two ticks: the default path, bit for bit."""
    for cfg in (SNNConfig(surrogate="sigmoid"), SNNConfig(ticks=2)):
        assert not fused_layer.snn_supported(cfg)
        old, new = (_model("snn", [64], 1, **kernels) for kernels in ({}, {"fused_layer": True}))
        old.cfg = new.cfg = old.lif.cfg = new.lif.cfg = old.readout.cfg = new.readout.cfg = cfg
        new.load_state_dict(old.state_dict())
        inputs = _inputs(old, 1024, 1)
        for a, b in zip(_snn_grads(old, *inputs), _snn_grads(new, *inputs)):
            assert torch.equal(a, b)


@needs_cc
@pytest.mark.parametrize("net", ["ann", "snn"])
@pytest.mark.parametrize("topology", [[16], [8, 8]])
def test_a_run_with_the_setting_trains_and_repeats(net, topology):
    """Two updates of a Cartpole net (the whole-layer kernel, and the heads
    kernel) through the real trainer, twice: finite and the same bits."""
    def run(fused):
        spec = RunSpec.from_dict({"task": "cartpole", "net": net, "topology": topology, "member_seeds": [0, 1],
                                  "ppo": {"envs": 64, "updates": 2, "eval_envs": 4, "fused_layer": fused}})
        agent = build_agent(spec, 4, 1, torch.device("cpu"))
        assert agent.model.fused_layer is fused
        return train(spec)
    a, b = run(True), run(True)
    assert [r.eval_return for r in a] == [r.eval_return for r in b]
    assert all(r.status == "ok" and torch.isfinite(torch.tensor(r.eval_return)) for r in a)
