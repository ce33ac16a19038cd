"""One job: K seeds of one (task, net, topology), trained together.

:func:`run_group` is the whole contract between ``runners`` and whatever calls
it (the sweep, a search, a test): a :class:`RunSpec` in, one result record per
seed out (keys in docs/ledger.md).
"""
from __future__ import annotations

import math
import time
from typing import Callable

import torch

from .envs.base import member_generators
from .networks import build_model
from .ppo import PPO, train
from .spec import RunSpec
from .tasks import make_env

EVAL_SEED_OFFSET = 10_000  # evaluation envs draw initial states from a stream of their own


def run_group(spec: RunSpec | dict, on_update: Callable[[int, dict], None] | None = None) -> list[dict]:
    """Train and evaluate every seed of ``spec``; returns one record per seed.

    ``on_update(update, row)`` is called after each PPO update with per-member
    lists (``row[key][k]``); it may raise to stop the job (e.g. a pruner).
    """
    if isinstance(spec, dict):
        spec = RunSpec.from_dict(spec)
    if spec.threads > 0:
        torch.set_num_threads(spec.threads)
    if spec.task == "tracking":
        from .tracking import run_tracking

        return run_tracking(spec, on_update)
    device = torch.device(spec.device)
    cfg = spec.ppo
    env = make_env(spec.task, spec.seeds, cfg.envs, device, **spec.task_options)
    net_gens = member_generators(spec.seeds, "cpu", salt=2)
    model = build_model(spec.net, len(spec.seeds), env.obs_dim, env.act_dim, spec.topology,
                        net_gens, spec.snn, spec.popsan).to(device)
    agent = PPO(model, cfg, env.obs_dim, device, member_generators(spec.seeds, device, salt=3))

    t0 = time.perf_counter()
    curve = train(agent, env, on_update)
    _sync(device)
    train_seconds = time.perf_counter() - t0

    eval_returns = [math.nan] * len(spec.seeds)
    eval_seconds = 0.0
    if cfg.eval:
        eval_env = make_env(spec.task, [s + EVAL_SEED_OFFSET for s in spec.seeds], cfg.eval_envs or cfg.envs,
                            device, **spec.task_options)
        t0 = time.perf_counter()
        eval_returns = agent.evaluate(eval_env).tolist()
        _sync(device)
        eval_seconds = time.perf_counter() - t0

    if spec.checkpoint:
        torch.save({"spec": spec.to_dict(), "model": model.state_dict(),
                    "obs_scaler": agent.obs_scaler.state_dict(),
                    "value_scaler": agent.value_scaler.state_dict()}, spec.checkpoint)

    n_params = model.n_params()
    records = []
    for k, seed in enumerate(spec.seeds):
        ok = bool(agent.active[k])
        records.append({
            "seed": seed,
            "status": "ok" if ok else "diverged",
            "reason": None if ok else agent.reasons[k],
            "eval_return": _finite_or_none(eval_returns[k]) if ok else None,
            "eval_loss": None,
            "train_seconds": train_seconds,
            "eval_seconds": eval_seconds,
            "n_params": n_params,
            "device": str(device),
            "metrics": {"members": len(spec.seeds), "updates_done": len(curve["update"])},
            "curve": {key: [row[k] for row in rows] for key, rows in curve.items()},
        })
    return records


def _finite_or_none(x: float) -> float | None:
    return x if math.isfinite(x) else None


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)
