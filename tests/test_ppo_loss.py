"""The PPO loss with its gradient written out (runners/ppo_loss.py, ``ppo.fused_loss``).

Against the autograd path of the real trainer's loss (:meth:`PPO._loss`) on a
real rollout's minibatch: in float64 the same losses and parameter gradients
to float64 rounding, with the ratio and the value clipped on both sides, at
a tie (every ratio 1, the first epoch), with and without value clipping, for
one- and multi-step sequences; in float32 as close to float64 as autograd's
own float32 path. A one-sample case against values worked by hand. Real runs
with the setting, and its op count against autograd's.
"""
from __future__ import annotations

import dataclasses
import math

import pytest
import torch

from bench.common import op_counter
from runners import RunSpec
from runners.ppo import EpisodeTracker, gaussian_log_prob
from runners.ppo_loss import clipped_loss
from runners.rl import build_agent, train
from runners.tasks import make_env

LOSSES = ("policy_loss", "value_loss", "kl", "entropy")


def _agent_and_minibatch(net: str, dtype: torch.dtype, *, value_clip: float = 0.2, bptt: int = 1,
                         perturb: float = 0.0):
    """A Cartpole agent after one real rollout, and its first-epoch minibatch
    (scaled observations), model and batch in ``dtype``. ``perturb`` moves
    every weight by that much noise after the rollout, so that ratios and
    value predictions leave their clip ranges."""
    spec = RunSpec.from_dict({"task": "cartpole", "net": net, "topology": [16, 16], "member_seeds": [0, 1],
                              "ppo": {"envs": 32, "rollouts": 8, "value_clip": value_clip, "bptt": bptt}})
    env = make_env(spec.task, spec.member_seeds, spec.ppo.envs, "cpu")
    agent = build_agent(spec, env.obs_dim, env.act_dim, torch.device("cpu"))
    obs = env.reset()
    state = agent.model.initial_state(env.envs, "cpu")
    tracker = EpisodeTracker(torch.zeros(2, env.envs), torch.zeros(2, env.envs))
    roll, obs, state = agent.collect(env, obs, state, tracker)
    batch = agent.batch(roll, obs, state)
    mb = batch._replace(obs=agent._normalize_obs(batch.obs))
    g = torch.Generator().manual_seed(7)
    with torch.no_grad():
        for p in agent.model.parameters():
            p.add_(perturb * torch.randn(p.shape, generator=g))
    agent.model.to(dtype)
    mb = type(mb)(*(x.to(dtype) if x.is_floating_point() else x for x in mb))
    return agent, mb


def _loss_and_grads(agent, mb, fused: bool):
    agent.cfg = dataclasses.replace(agent.cfg, fused_loss=fused)
    agent.model.zero_grad()
    losses = agent.loss(mb)
    # member-specific weights, so that a mix-up of members shows
    weights = torch.arange(1.0, losses["policy_loss"].shape[0] + 1, dtype=losses["policy_loss"].dtype)
    (weights * (losses["policy_loss"] + agent.cfg.value_loss_scale * losses["value_loss"])).sum().backward()
    return ([losses[k].detach().clone() for k in LOSSES],
            [p.grad.clone() for p in agent.model.parameters() if p.grad is not None])


def _max_err(a, b):
    return max((x.double() - y.double()).abs().max().item() for x, y in zip(a, b))


@pytest.mark.parametrize("net", ["ann", "snn"])
@pytest.mark.parametrize("value_clip", [0.2, 0.0])
@pytest.mark.parametrize("perturb", [0.0, 0.3])
def test_float64_the_same_as_autograds_loss(net, value_clip, perturb):
    agent, mb = _agent_and_minibatch(net, torch.float64, value_clip=value_clip, perturb=perturb)
    if perturb:  # the clipped branches are taken, on both sides
        with torch.no_grad():
            mean, pred, _ = agent.model(mb.obs[0], mb.state)
            ratio = torch.exp(gaussian_log_prob(mb.actions[0], mean, agent.log_std()) - mb.log_prob[0])
            assert (ratio < 0.8).any() and (ratio > 1.2).any()
            if value_clip:
                step = pred - mb.values[0]
                assert (step < -value_clip).any() and (step > value_clip).any()
    ref_losses, ref_grads = _loss_and_grads(agent, mb, fused=False)
    losses, grads = _loss_and_grads(agent, mb, fused=True)
    assert len(grads) == len(ref_grads) > 0
    assert _max_err(losses, ref_losses) < 1e-12
    assert _max_err(grads, ref_grads) < 1e-12


def test_multi_step_sequences():
    """bptt 4: [4, K, b] minibatches, the SNN's membrane carried through them."""
    agent, mb = _agent_and_minibatch("snn", torch.float64, bptt=4, perturb=0.3)
    assert mb.obs.shape[0] == 4
    ref_losses, ref_grads = _loss_and_grads(agent, mb, fused=False)
    losses, grads = _loss_and_grads(agent, mb, fused=True)
    assert _max_err(losses, ref_losses) < 1e-12
    assert _max_err(grads, ref_grads) < 1e-12


def test_float32_as_close_to_float64_as_autograds_float32():
    agent64, mb64 = _agent_and_minibatch("ann", torch.float64, perturb=0.3)
    truth = _loss_and_grads(agent64, mb64, fused=False)
    agent32, mb32 = _agent_and_minibatch("ann", torch.float32, perturb=0.3)
    autograd32 = _loss_and_grads(agent32, mb32, fused=False)
    fused32 = _loss_and_grads(agent32, mb32, fused=True)
    for ours, theirs, exact in zip(fused32, autograd32, truth):
        assert _max_err(ours, exact) <= 4 * _max_err(theirs, exact) + 1e-7


def test_one_sample_by_hand():
    """L = K = b = A = 1: mu 0.5, a 1, log sigma log 2 (z = 0.25), old log p
    -1.5, A 2, V 0.1, v 0.5, R 1, clips 0.2 and 0.2."""
    t = lambda v: torch.tensor(v, dtype=torch.float64).reshape(1, 1, 1, -1)  # noqa: E731
    mean, log_std = t([0.5]).requires_grad_(), torch.tensor([[math.log(2.0)]], dtype=torch.float64).requires_grad_()
    pred = t([0.5])[..., 0].requires_grad_()
    logp = -0.5 * 0.25 ** 2 - math.log(2.0) - 0.5 * math.log(2 * math.pi)
    ratio = math.exp(logp + 1.5)  # 0.9545...: inside [0.8, 1.2]
    policy, value, kl = clipped_loss(mean, pred, log_std, t([1.0]), t([-1.5])[..., 0], t([2.0])[..., 0],
                                     t([0.1])[..., 0], t([1.0])[..., 0], 0.2, 0.2)
    assert policy.item() == pytest.approx(-2.0 * ratio, rel=1e-12)
    # v - V = 0.4 is clipped to 0.2: v' = 0.3, (R - v')^2 = 0.49, and no gradient reaches v
    assert value.item() == pytest.approx(0.49, rel=1e-12)
    assert kl.item() == pytest.approx((ratio - 1) - math.log(ratio), rel=1e-12)
    (policy + value).sum().backward()
    # d(-A r)/d mu = -A r z / sigma; d(-A r)/d log sigma = -A r (z^2 - 1)
    assert mean.grad.item() == pytest.approx(-2.0 * ratio * 0.25 / 2.0, rel=1e-12)
    assert log_std.grad.item() == pytest.approx(-2.0 * ratio * (0.25 ** 2 - 1), rel=1e-12)
    assert pred.grad.item() == 0.0


def test_fewer_ops_than_autograds_loss():
    """The point of the setting: one optimizer step's loss, forward and backward, in fewer ops."""
    agent, mb = _agent_and_minibatch("ann", torch.float32, perturb=0.3)
    counts = []
    for fused in (False, True):
        with op_counter() as counter:
            _loss_and_grads(agent, mb, fused)
        counts.append(counter.ops)
    assert counts[1] < 0.85 * counts[0], counts  # 135 against 171 for this net


@pytest.mark.parametrize("net", ["ann", "snn"])
def test_a_run_with_the_setting_trains_and_repeats(net):
    """Two updates through the real trainer, twice: finite, the same bits
    both times, and its first update's losses within float32 rounding of
    the autograd loss's (the same policy acted, so only the loss differs)."""
    def run(fused):
        rows = []
        spec = RunSpec.from_dict({"task": "cartpole", "net": net, "topology": [8], "member_seeds": [0, 1],
                                  "ppo": {"envs": 64, "updates": 2, "eval_envs": 4, "fused_loss": fused}})
        records = train(spec, on_update=lambda u, row: rows.append(row))
        return records, rows
    (a, rows_a), (b, _), (_, rows_ref) = run(True), run(True), run(False)
    assert [r.eval_return for r in a] == [r.eval_return for r in b]
    assert all(r.status == "ok" and math.isfinite(r.eval_return) for r in a)
    for key in ("policy_loss", "value_loss"):
        assert rows_a[0][key] == pytest.approx(rows_ref[0][key], rel=1e-3, abs=1e-6)
