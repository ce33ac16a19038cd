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
from .ppo import PPO, BestCheckpoint, train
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

    k = len(spec.seeds)
    best = BestCheckpoint(k, cfg.checkpoint_interval, cfg.write_interval, cfg.rollouts) \
        if cfg.checkpoint_interval > 0 else None

    t0 = time.perf_counter()
    curve = train(agent, env, on_update, best)
    _sync(device)
    train_seconds = time.perf_counter() - t0

    eval_returns = [math.nan] * k
    best_returns = [math.nan] * k
    eval_seconds = best_seconds = 0.0
    final = {part: {key: v.detach().clone() for key, v in sd.items()} for part, sd in agent.state_dicts().items()}
    if cfg.eval:
        t0 = time.perf_counter()
        eval_returns = _evaluate(agent, spec, device)
        eval_seconds = time.perf_counter() - t0
        if best is not None and best.state is not None:
            # Same evaluation envs and initial states as the final policy's.
            t0 = time.perf_counter()
            agent.load_state_dicts(best.state)
            best_returns = _evaluate(agent, spec, device)
            agent.load_state_dicts(final)
            best_seconds = time.perf_counter() - t0

    if spec.checkpoint:
        torch.save({"spec": spec.to_dict(), **final,
                    "best": best.state if best is not None else None}, spec.checkpoint)

    n_params = model.n_params()
    records = []
    for m, seed in enumerate(spec.seeds):
        ok = bool(agent.active[m])
        has_best = best is not None and best.update[m] is not None
        records.append({
            "seed": seed,
            "status": "ok" if ok else "diverged",
            "reason": None if ok else agent.reasons[m],
            "eval_return": _finite_or_none(eval_returns[m]) if ok else None,
            # skrl's best_agent: a run that diverged after its best checkpoint still has one.
            "eval_return_best": _finite_or_none(best_returns[m]) if has_best else None,
            "eval_loss": None,
            "train_seconds": train_seconds,
            "eval_seconds": eval_seconds,
            "n_params": n_params,
            "device": str(device),
            "metrics": {"members": k, "updates_done": len(curve["update"]),
                        "best_update": best.update[m] if has_best else None,
                        "best_score": float(best.score[m]) if has_best else None,
                        "eval_best_seconds": best_seconds},
            "curve": {key: [row[m] for row in rows] for key, rows in curve.items()},
        })
    return records


def evaluate_checkpoint(path: str, which: str = "final", eval_envs: int = 0) -> list[float]:
    """Re-evaluate a checkpoint written by :func:`run_group` (``spec.checkpoint``):
    model and scalers restored, the same evaluation as the run's. Returns the
    mean evaluation return per seed; with the run's own env count it equals the
    recorded ``eval_return`` (``which="best"``: ``eval_return_best``) exactly.
    ``eval_envs`` > 0 evaluates on that many environments instead."""
    if which not in ("final", "best"):
        raise ValueError(f"which: '{which}'; allowed: final, best")
    saved = torch.load(path, map_location="cpu", weights_only=False)
    spec = RunSpec.from_dict(saved["spec"])
    state = saved if which == "final" else saved.get("best")
    if state is None:
        raise ValueError(f"{path} holds no best checkpoint (the run had none, or ppo.checkpoint_interval=0)")
    if eval_envs > 0:
        spec.ppo.eval_envs = eval_envs
    device = torch.device(spec.device)
    env = make_env(spec.task, spec.seeds, 1, device, **spec.task_options)
    model = build_model(spec.net, len(spec.seeds), env.obs_dim, env.act_dim, spec.topology,
                        member_generators(spec.seeds, "cpu", salt=2), spec.snn, spec.popsan).to(device)
    agent = PPO(model, spec.ppo, env.obs_dim, device, member_generators(spec.seeds, device, salt=3))
    agent.load_state_dicts({part: state[part] for part in ("model", "obs_scaler", "value_scaler")})
    return _evaluate(agent, spec, device)


def _evaluate(agent: PPO, spec: RunSpec, device: torch.device) -> list[float]:
    """Mean evaluation return per member of the agent's current policy, on a
    fresh set of evaluation envs (the same initial states on every call)."""
    cfg = spec.ppo
    env = make_env(spec.task, [s + EVAL_SEED_OFFSET for s in spec.seeds], cfg.eval_envs or cfg.envs,
                   device, **spec.task_options)
    returns = agent.evaluate(env).tolist()
    _sync(device)
    return returns


def _finite_or_none(x: float) -> float | None:
    return x if math.isfinite(x) else None


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)
