"""Numerics of the training core against hand-computed values and peer libraries."""
import math

import numpy as np
import pytest
import torch

from runners.rng import member_generators
from runners.networks import LIF, SNN, StackedLinear
from runners.optim import MemberAdam, kl_adaptive
from runners.ppo import compute_gae, gaussian_log_prob
from runners.scaler import RunningScaler
from runners.spec import SNNConfig
from runners.surrogates import spike

torch.set_num_threads(1)


# -- surrogates --------------------------------------------------------------

@pytest.mark.parametrize("kind,a,x,expected", [
    # rectangular: 1/a inside |x| < a/2, else 0
    ("rectangular", 0.5, [0.0, 0.2, 0.26, -0.3], [2.0, 2.0, 0.0, 0.0]),
    ("rectangular", 1.0, [0.49, 0.51], [1.0, 0.0]),
    # polynomial: sqrt(a)/2 - a|x|/4 inside |x| < 2/sqrt(a); a = 0.25 -> 0.25 - |x|/16, |x| < 4
    ("polynomial", 0.25, [0.0, 2.0, -3.0, 4.5], [0.25, 0.125, 0.25 - 3 / 16, 0.0]),
    # sigmoid: at x = 0, 1/(4a); at x = a*ln(3), e^-ln3/(1+e^-ln3)^2 / a = (1/3)/(16/9)/a = 3/(16a)
    ("sigmoid", 0.5, [0.0, 0.5 * math.log(3.0)], [0.5, 3 / 8]),
    # gaussian: 1/sqrt(2 pi a) at 0; times e^-1 at x^2 = 2a
    ("gaussian", 0.5, [0.0, 1.0], [1 / math.sqrt(math.pi), math.exp(-1) / math.sqrt(math.pi)]),
])
def test_surrogate_gradients_match_hand_values(kind, a, x, expected):
    v = torch.tensor(x, dtype=torch.float64, requires_grad=True)
    s = spike(v, kind, a)
    assert s.tolist() == [1.0 if xi > 0 else 0.0 for xi in x]
    s.sum().backward()
    np.testing.assert_allclose(v.grad.numpy(), expected, rtol=1e-12)


def test_unknown_surrogate_is_named():
    with pytest.raises(ValueError, match="unknown surrogate 'tanh'; allowed: rectangular"):
        spike(torch.zeros(1), "tanh")


# -- LIF against snnTorch ------------------------------------------------------

def test_lif_matches_snntorch_forward_and_backward():
    snn = pytest.importorskip("snntorch")
    from snntorch import surrogate

    beta, thr, a = 0.2, 0.5, 0.5

    def rect(input_, grad_input, spikes):
        return grad_input * (input_.abs() < a / 2).float() / a

    ref = snn.Leaky(beta=beta, threshold=thr, reset_mechanism="zero",
                    spike_grad=surrogate.custom_surrogate(rect))
    # snnTorch always detaches its reset signal.
    ours = LIF(SNNConfig(decay=beta, threshold=thr, width=a, detach_reset=True))
    g = torch.Generator().manual_seed(0)
    currents = (torch.rand(6, 1, 5, 7, generator=g) * 1.2)  # [T, K=1, B, n], many spikes
    c1 = currents.clone().requires_grad_(True)
    c2 = currents.clone().requires_grad_(True)
    mem_ref = torch.zeros(1, 5, 7)
    v = torch.zeros(1, 5, 7)
    out_ref, out_ours = [], []
    for t in range(6):
        s_ref, mem_ref = ref(c1[t], mem_ref)
        s_ours, v = ours(c2[t], v)
        out_ref.append(s_ref * 1.0 + mem_ref * 0.3)
        out_ours.append(s_ours * 1.0 + v * 0.3)
        torch.testing.assert_close(s_ours, s_ref)
        torch.testing.assert_close(v, mem_ref)
    assert 0 < torch.stack(out_ref).detach().mean()
    torch.stack(out_ref).sum().backward()
    torch.stack(out_ours).sum().backward()
    torch.testing.assert_close(c2.grad, c1.grad)
    assert c1.grad.abs().sum() > 0


def test_nonspiking_readout_and_soft_reset_by_hand():
    cfg = SNNConfig(decay=0.2, threshold=0.5)
    readout = LIF(cfg, spiking=False)
    v = torch.tensor([[[1.0]]])
    out, v = readout(torch.tensor([[[0.3]]]), v)
    assert out.item() == pytest.approx(0.2 * 1.0 + 0.3) and v.item() == out.item()
    soft = LIF(SNNConfig(decay=0.2, threshold=0.5, reset="soft"))
    s, v2 = soft(torch.tensor([[[0.1]]]), torch.tensor([[[0.8]]]))  # previous step spiked (0.8 > 0.5)
    assert v2.item() == pytest.approx(0.2 * 0.8 - 0.5 + 0.1) and s.item() == 0.0
    hard = LIF(cfg)
    s, v3 = hard(torch.tensor([[[0.1]]]), torch.tensor([[[0.8]]]))
    assert v3.item() == pytest.approx(0.1) and s.item() == 0.0


def test_detach_reset_changes_only_the_gradient():
    torch.manual_seed(0)
    c = torch.rand(4, 1, 3, 5) * 1.5
    grads = []
    for detach in (False, True):
        lif = LIF(SNNConfig(detach_reset=detach))
        x = c.clone().requires_grad_(True)
        v = torch.zeros(1, 3, 5)
        total = 0
        for t in range(4):
            s, v = lif(x[t], v)
            total = total + v.sum()
        total.backward()
        grads.append(x.grad)
    assert not torch.allclose(grads[0], grads[1])


def test_snn_state_layout_and_ticks():
    gens = member_generators([0], "cpu", salt=2)
    net = SNN(1, 4, 1, [8, 6], gens, SNNConfig(ticks=3))
    assert net.state_size == 8 + 6 + 1 + 1
    state = net.initial_state(5, "cpu")
    mean, value, new = net(torch.randn(1, 5, 4), state)
    assert mean.shape == (1, 5, 1) and value.shape == (1, 5) and new.shape == (1, 5, 16)
    # the readout membranes are the outputs
    torch.testing.assert_close(new[..., 14:15], mean)
    torch.testing.assert_close(new[..., 15], value)


def test_stacked_linear_matches_nn_linear_init_and_output():
    g = torch.Generator().manual_seed(7)
    lin = StackedLinear(1, 3, 2, [g])
    g2 = torch.Generator().manual_seed(7)
    w = torch.empty(2, 3).uniform_(-1 / math.sqrt(3), 1 / math.sqrt(3), generator=g2)
    b = torch.empty(2).uniform_(-1 / math.sqrt(3), 1 / math.sqrt(3), generator=g2)
    x = torch.randn(1, 4, 3)
    torch.testing.assert_close(lin(x)[0], torch.nn.functional.linear(x[0], w, b))


# -- PPO pieces ------------------------------------------------------------------

def test_gae_hand_computed():
    # T = 3, one env; done after step 1. gamma 0.5, lambda 0.5.
    r = torch.tensor([[1.0], [2.0], [3.0]])
    v = torch.tensor([[0.5], [1.0], [1.5]])
    d = torch.tensor([[False], [True], [False]])
    last = torch.tensor([2.0])
    ret, adv = compute_gae(r, d, v, last, 0.5, 0.5)
    a2 = 3.0 - 1.5 + 0.5 * 2.0                 # 2.5
    a1 = 2.0 - 1.0                              # done: no bootstrap -> 1.0
    a0 = 1.0 - 0.5 + 0.5 * (1.0 + 0.5 * a1)     # 1.25
    torch.testing.assert_close(adv[:, 0], torch.tensor([a0, a1, a2]))
    torch.testing.assert_close(ret, adv + v)


def test_running_scaler_matches_numpy():
    rng = np.random.default_rng(0)
    batches = [rng.normal(3.0, 2.0, size=(2, 50, 3)) for _ in range(4)]
    sc = RunningScaler(2, 3, "cpu")
    for b in batches:
        sc.update(torch.tensor(b, dtype=torch.float64).float())
    for k in range(2):
        # skrl's parallel-variance merge, in numpy, from the prior (mean 0, var 1, count 1)
        run_mean, run_var, count = np.zeros(3), np.ones(3), 1.0
        for b in batches:
            bm, bv, bn = b[k].mean(0), b[k].var(0, ddof=1), len(b[k])
            delta = bm - run_mean
            tot = count + bn
            m2 = run_var * count + bv * bn + delta**2 * count * bn / tot
            run_mean, run_var, count = run_mean + delta * bn / tot, m2 / tot, tot
        np.testing.assert_allclose(sc.mean[k].numpy(), run_mean, rtol=1e-5)
        np.testing.assert_allclose(sc.var[k].numpy(), run_var, rtol=1e-5)
        # after 200 samples the prior barely matters: close to numpy's plain statistics
        allx = np.concatenate([b[k] for b in batches])
        np.testing.assert_allclose(sc.mean[k].numpy(), allx.mean(0), rtol=0.02)
        np.testing.assert_allclose(sc.var[k].numpy(), allx.var(0), rtol=0.05)
    x = torch.tensor([[[100.0, 3.0, -100.0]]]).expand(2, 1, 3)
    z = sc.normalize(x)
    assert z.max() == 5.0 and z.min() == -5.0
    torch.testing.assert_close(sc.denormalize(sc.normalize(x[:, :, 1:2].expand(2, 1, 3))),
                               x[:, :, 1:2].expand(2, 1, 3), rtol=1e-5, atol=1e-5)


def test_kl_adaptive_schedule():
    lr = torch.tensor([3e-4, 3e-4, 3e-4, 1e-6, 9e-3])
    kl = torch.tensor([0.02, 0.001, 0.008, 0.5, 0.0])
    out = kl_adaptive(lr, kl, 0.008, 1e-6, 1e-2)
    torch.testing.assert_close(out, torch.tensor([2e-4, 4.5e-4, 3e-4, 1e-6, 1e-2]))
    assert torch.equal(kl_adaptive(lr, kl, 0.0, 1e-6, 1e-2), lr)


def test_member_adam_matches_torch_adam_and_clips_per_member():
    """Two members, two parameters of different rank (a weight and a log-std):
    each member is its own torch Adam with its own global-norm clip."""
    torch.manual_seed(0)
    p0, q0 = torch.randn(2, 3, 4), torch.randn(2, 2)
    ours = [p0.clone().requires_grad_(True), q0.clone().requires_grad_(True)]
    refs = [[p0[k].clone().requires_grad_(True), q0[k].clone().requires_grad_(True)] for k in range(2)]
    opt = MemberAdam(ours, torch.tensor([1e-2, 3e-3]))
    ref_opts = [torch.optim.Adam(refs[0], lr=1e-2), torch.optim.Adam(refs[1], lr=3e-3)]
    scale = torch.tensor([10.0, 0.1])
    for _ in range(5):
        gp, gq = torch.randn(2, 3, 4) * scale.view(2, 1, 1), torch.randn(2, 2) * scale.view(2, 1)
        ours[0].grad, ours[1].grad = gp.clone(), gq.clone()
        norms = opt.clip_grad_norm(1.0)
        opt.step()
        for k in range(2):
            refs[k][0].grad, refs[k][1].grad = gp[k].clone(), gq[k].clone()
            ref_norm = torch.nn.utils.clip_grad_norm_(refs[k], 1.0)
            torch.testing.assert_close(norms[k], ref_norm)
            ref_opts[k].step()
    for k in range(2):
        for i in range(2):
            torch.testing.assert_close(ours[i][k].detach(), refs[k][i].detach(), rtol=1e-5, atol=1e-6)


def test_member_adam_leaves_inactive_members_untouched_even_with_nan_gradients():
    p = torch.randn(3, 4, requires_grad=True)
    before = p.detach().clone()
    opt = MemberAdam([p], torch.full((3,), 1e-2))
    g = torch.randn(3, 4)
    g[1] = float("nan")
    p.grad = g
    opt.step(torch.tensor([True, False, True]))
    assert torch.equal(p[1].detach(), before[1])
    assert torch.isfinite(p.detach()).all() and not torch.equal(p[0].detach(), before[0])


def test_gaussian_log_prob_matches_torch_distributions():
    mean = torch.randn(2, 5, 3)
    ls = torch.randn(2, 3) * 0.3
    a = torch.randn(2, 5, 3)
    ref = torch.distributions.Normal(mean, ls.exp().unsqueeze(1)).log_prob(a).sum(-1)
    torch.testing.assert_close(gaussian_log_prob(a, mean, ls), ref)


def test_member_adam_lr_scale_matches_torch_adam_param_groups():
    """A second learning rate for some parameters (a critic's) is torch Adam with two param groups."""
    torch.manual_seed(1)
    actor0, critic0 = torch.randn(1, 3, 2), torch.randn(1, 4)
    ours = [actor0.clone().requires_grad_(True), critic0.clone().requires_grad_(True)]
    ref = [actor0[0].clone().requires_grad_(True), critic0[0].clone().requires_grad_(True)]
    opt = MemberAdam(ours, torch.tensor([1e-5]), lr_scale=[1.0, 10.0])
    ref_opt = torch.optim.Adam([{"params": [ref[0]], "lr": 1e-5}, {"params": [ref[1]], "lr": 1e-4}])
    for _ in range(4):
        ga, gc = torch.randn(1, 3, 2), torch.randn(1, 4)
        ours[0].grad, ours[1].grad = ga.clone(), gc.clone()
        ref[0].grad, ref[1].grad = ga[0].clone(), gc[0].clone()
        opt.step()
        ref_opt.step()
    for mine, theirs in zip(ours, ref):
        torch.testing.assert_close(mine[0].detach(), theirs.detach(), rtol=1e-6, atol=1e-9)
    with pytest.raises(ValueError, match="lr_scale"):
        MemberAdam(ours, torch.tensor([1e-5]), lr_scale=[1.0])


def test_disabled_scaler_is_the_identity_without_clip():
    """ppo.state_scaler / value_scaler = false: raw values in and out, statistics never absorbed."""
    s = RunningScaler(2, 3, "cpu", clip=5.0, enabled=False)
    x = torch.tensor([[[100.0, -7.0, 0.5]], [[1e4, 2.0, -3.0]]])
    s.update(x)
    assert torch.equal(s.normalize(x), x) and torch.equal(s.denormalize(x), x)
    assert torch.equal(s.mean, torch.zeros(2, 3, dtype=torch.float64)) and torch.equal(s.count, torch.ones(2, 1, dtype=torch.float64))
