"""The clipped PPO loss with its gradient written out: the setting ``ppo.fused_loss``.

Autograd builds the loss of :meth:`runners.ppo.PPO._loss` from about 30
elementwise ops and differentiates it with about 65 more, each a pass over
the minibatch's [L, K, b] samples. For a small net (Cartpole's [8]) those
ops, not the net, are most of an optimizer step: each costs the dispatch and
autograd bookkeeping of an op whatever its size (docs/performance.md). Here
the loss is one autograd node: its forward computes the losses and the few
per-sample factors the gradient needs, its backward forms the gradients of
the actor's mean, the critic's prediction and the log-std from them, about 55
ops in all. On a GPU the same count is the number of kernel launches.

The gradient, per sample i of member k (n = L b samples, z = (a - mu) / sigma,
r the probability ratio, A the advantage, eps the ratio clip):

    d policy_loss / d log p_i = -(A_i r_i / n) [r_i in [1-eps, 1+eps] or A_i r_i < A_i clip(r_i)]
    d log p_i / d mu_ia = z_ia / sigma_a,    d log p_i / d log sigma_a = z_ia^2 - 1
    d value_loss / d v_i = -(2 / n) (R_i - v'_i) [|v_i - V_i| <= c]

with v'_i = V_i + clip(v_i - V_i, -c, c) the clipped prediction (c the value
clip, none when 0). The bracket is the gradient autograd gives torch.minimum
(split between its operands at a tie, the whole of it here, since a tie
within the clip range has both operands' gradient) and torch.clamp (passed
at the range's ends). The values agree with the autograd path to float32
rounding but are not the same bits (other op order), so the setting is off
by default; tests/test_ppo_loss.py checks both against float64.
"""
from __future__ import annotations

import math

import torch

HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)


class _ClippedLoss(torch.autograd.Function):
    @staticmethod
    def forward(ctx, mean, pred, log_std, actions, old_log_prob, advantages, values, returns,
                ratio_clip: float, value_clip: float):
        n = mean.shape[0] * mean.shape[2]
        inv_std = torch.exp(-log_std)[:, None, :]                        # [K, 1, A]
        z = (actions - mean) * inv_std                                   # [L, K, b, A]
        z2 = z * z
        logp = (z2.sum(-1) * -0.5).sub_((log_std.sum(-1) + log_std.shape[-1] * HALF_LOG_2PI)[:, None])
        log_ratio = logp.sub_(old_log_prob)                              # [L, K, b]
        ratio = torch.exp(log_ratio)
        kl = ((ratio - 1).sub_(log_ratio)).mean((0, 2))
        clipped_ratio = ratio.clamp(1 - ratio_clip, 1 + ratio_clip)
        surrogate, clipped = advantages * ratio, advantages * clipped_ratio
        policy_loss = -torch.minimum(surrogate, clipped).mean((0, 2))
        # d policy_loss / d log p, per unit of the loss's own gradient
        passes = (clipped_ratio == ratio).logical_or_(surrogate < clipped)
        d_logp = surrogate.mul_(passes).mul_(-1.0 / n)
        if value_clip > 0:
            step = pred - values
            kept = step.clamp(-value_clip, value_clip)
            err = returns - (values + kept)
            d_pred = (err * (kept == step)).mul_(-2.0 / n)
        else:
            err = returns - pred
            d_pred = err * (-2.0 / n)
        value_loss = (err * err).mean((0, 2))
        ctx.save_for_backward(d_logp, d_pred, z * inv_std, z2.sub_(1.0))
        ctx.mark_non_differentiable(kl)
        return policy_loss, value_loss, kl

    @staticmethod
    def backward(ctx, g_policy, g_value, _g_kl):
        d_logp, d_pred, dlogp_dmean, dlogp_dlogstd = ctx.saved_tensors
        g_logp = (d_logp * g_policy[:, None]).unsqueeze(-1)               # [L, K, b, 1]
        g_mean = g_logp * dlogp_dmean
        g_log_std = (g_logp * dlogp_dlogstd).sum((0, 2))
        g_pred = d_pred * g_value[:, None]
        return g_mean, g_pred, g_log_std, None, None, None, None, None, None, None


def clipped_loss(mean: torch.Tensor, pred: torch.Tensor, log_std: torch.Tensor, actions: torch.Tensor,
                 old_log_prob: torch.Tensor, advantages: torch.Tensor, values: torch.Tensor, returns: torch.Tensor,
                 ratio_clip: float, value_clip: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """PPO's clipped surrogate, (clipped) value loss and approximate KL, each [K].

    mean, actions [L, K, b, A]; pred (the critic's prediction), old_log_prob,
    advantages, values (the acting critic's), returns [L, K, b]; log_std
    [K, A], already clamped. ``value_clip`` 0: no value clipping. Each loss
    is the mean over (L, b); the KL carries no gradient. The same values as
    :meth:`runners.ppo.PPO._loss`'s autograd path to float32 rounding.
    """
    return _ClippedLoss.apply(mean, pred, log_std, actions, old_log_prob, advantages, values, returns,
                              float(ratio_clip), float(value_clip))
