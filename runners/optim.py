"""Adam with one learning rate and one gradient-norm clip per member.

Adam is elementwise, so one optimizer over stacked ``[K, ...]`` parameters is K
independent Adams; what members must not share is the learning rate (each has
its own KL-adaptive schedule) and the gradient-norm clip (each member's own
global norm). The arithmetic follows ``torch.optim.Adam`` (default betas, eps,
no weight decay) operation for operation so that a 1-member run matches it.
"""
from __future__ import annotations

import torch


class MemberAdam:
    def __init__(self, params: list[torch.Tensor], lr: torch.Tensor, betas=(0.9, 0.999), eps=1e-8):
        """params: tensors with leading dim K; lr: [K] learning rates."""
        self.params = list(params)
        self.lr = lr.clone()
        self.b1, self.b2 = betas
        self.eps = eps
        self.t = 0
        self.m = [torch.zeros_like(p) for p in self.params]
        self.v = [torch.zeros_like(p) for p in self.params]

    def zero_grad(self) -> None:
        for p in self.params:
            p.grad = None

    @torch.no_grad()
    def clip_grad_norm(self, max_norm: float) -> torch.Tensor:
        """Scale member k's gradients so their global L2 norm is <= max_norm
        (torch.nn.utils.clip_grad_norm_ per member). Returns the norms [K]."""
        sq = sum(p.grad.flatten(1).pow(2).sum(1) for p in self.params if p.grad is not None)
        norm = sq.sqrt()
        coef = (max_norm / (norm + 1e-6)).clamp(max=1.0)
        for p in self.params:
            if p.grad is not None:
                p.grad.mul_(coef.view(-1, *([1] * (p.dim() - 1))))
        return norm

    @torch.no_grad()
    def step(self, active: torch.Tensor | None = None) -> None:
        """One Adam step; members where ``active`` [K] is False are left untouched."""
        self.t += 1
        bc1 = 1 - self.b1 ** self.t
        bc2_sqrt = (1 - self.b2 ** self.t) ** 0.5
        for p, m, v in zip(self.params, self.m, self.v):
            if p.grad is None:
                continue
            g = p.grad
            view = (-1, *([1] * (p.dim() - 1)))
            if active is not None:
                g = torch.where(active.view(view), g, torch.zeros_like(g))
            m.lerp_(g, 1 - self.b1)
            v.mul_(self.b2).addcmul_(g, g, value=1 - self.b2)
            denom = (v.sqrt() / bc2_sqrt).add_(self.eps)
            upd = m / denom * (self.lr / bc1).view(view)
            if active is not None:
                upd = torch.where(active.view(view), upd, torch.zeros_like(upd))
            p.sub_(upd)


def kl_adaptive(lr: torch.Tensor, kl: torch.Tensor, target: float, lr_min: float, lr_max: float) -> torch.Tensor:
    """skrl's KLAdaptiveLR step, per member. lr, kl: [K].

    lr / 1.5 where kl > 2 * target, lr * 1.5 where kl < target / 2, clamped to
    [lr_min, lr_max] in the direction of the change; target 0 disables it.
    """
    if target <= 0:
        return lr
    down = (lr / 1.5).clamp(min=lr_min)
    up = (lr * 1.5).clamp(max=lr_max)
    return torch.where(kl > 2 * target, down, torch.where(kl < target / 2, up, lr))
