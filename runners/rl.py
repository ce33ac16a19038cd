"""The trainer of the RL tasks (cartpole, ant, ant_v4): PPO on K stacked members.

:func:`train` is the registry's trainer (runners/tasks.py): the batched env
of the task, the actor-critic of ``spec.net`` and :class:`runners.ppo.PPO`,
trained for ``ppo.updates`` updates, then the deterministic evaluation of
the final policy and of the best checkpoint. :func:`evaluate_checkpoint`
repeats that evaluation from a saved checkpoint.
"""
from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Callable

import torch

from .inference_cost import InferenceCounter
from .models import build_model
from .networks import ActorCritic
from .ppo import PPO, BestCheckpoint, train as train_ppo
from .record import RunRecord, member_records
from .resume import CheckpointError, MidRunCheckpoints, load_plain, warning_signal, write_atomic
from .rng import EVAL_SEED_OFFSET, Stream, member_generators
from .spec import RunSpec
from .validation import SpecError, check_spec
from .tasks import REGISTRY, make_env
from .timing import synchronize


def build_agent(spec: RunSpec, env_obs_dim: int, env_act_dim: int, device: torch.device) -> PPO:
    """The PPO agent of ``spec``: model (stream INIT, built on the CPU, then
    moved), action noise (stream ACTIONS, on ``device``) and, with
    ``ppo.shuffle``, the minibatch order (stream SHUFFLE, on the CPU)."""
    model = build_model(spec.net, len(spec.member_seeds), env_obs_dim, env_act_dim, spec.topology,
                        member_generators(spec.member_seeds, "cpu", salt=Stream.INIT), spec.snn, spec.popsan).to(device)
    if isinstance(model, ActorCritic):  # its kernel choices (runners/dense_kernels.py, runners/fused_layer.py)
        model.choose_kernels(spec.ppo)
    shuffle = member_generators(spec.member_seeds, "cpu", salt=Stream.SHUFFLE) if spec.ppo.shuffle else None
    return PPO(model, spec.ppo, env_obs_dim, device, member_generators(spec.member_seeds, device, salt=Stream.ACTIONS),
               shuffle_gens=shuffle)


def train(spec: RunSpec, on_update: Callable[[int, dict], None] | None = None) -> list[RunRecord]:
    """Train and evaluate every seed of ``spec``; one record per seed.

    ``on_update(update, row)`` is called after each PPO update with per-member
    lists (``row[key][k]``); it may raise to stop the job (e.g. a pruner).
    """
    device = torch.device(spec.device)
    cfg = spec.ppo
    env = make_env(spec.task, spec.member_seeds, cfg.envs, device, **spec.task_options)
    agent = build_agent(spec, env.obs_dim, env.act_dim, device)

    k = len(spec.member_seeds)
    best = BestCheckpoint(k, cfg.checkpoint_interval, cfg.write_interval) \
        if cfg.checkpoint_interval > 0 else None

    resume = MidRunCheckpoints(spec.resume, spec.resume_every_min, spec.resume_every_updates) \
        if spec.resume else None
    if resume is not None:
        resume.defer(warning_signal())  # a cluster's warning waits for the update in progress
    t0 = time.perf_counter()
    curve = train_ppo(agent, env, on_update, best, resume)
    synchronize(device)
    train_seconds = time.perf_counter() - t0 + (resume.prior_seconds if resume is not None else 0.0)

    eval_returns = [math.nan] * k
    best_returns = [math.nan] * k
    costs: list[dict | None] = [None] * k
    best_costs: list[dict | None] = [None] * k
    eval_seconds = best_seconds = 0.0
    final = {part: {key: v.detach().clone() for key, v in sd.items()} for part, sd in agent.state_dicts().items()}
    if cfg.eval:
        t0 = time.perf_counter()
        eval_returns, costs = evaluate(agent, spec, device)
        eval_seconds = time.perf_counter() - t0
        if best is not None and best.state is not None:
            # Same evaluation envs and initial states as the final policy's.
            t0 = time.perf_counter()
            agent.load_state_dicts(best.state)
            best_returns, best_costs = evaluate(agent, spec, device)
            agent.load_state_dicts(final)
            best_seconds = time.perf_counter() - t0

    if spec.checkpoint:
        # Atomic, and never through a symlink planted at the path (runners/resume.py).
        write_atomic({"spec": spec.to_dict(), **final, "best": best.state if best is not None else None},
                     Path(spec.checkpoint))

    if resume is not None:
        resume.clear()
    has_best = [best is not None and best.update[m] is not None for m in range(k)]
    metrics = [{"members": k, "updates_done": len(curve["update"]),
                "resumed_from_update": resume.resumed_from if resume is not None else 0,
                "best_update": best.update[m] if has_best[m] else None,
                "best_score": float(best.score[m]) if has_best[m] else None,
                "eval_best_seconds": best_seconds,
                # Like the scores: the final policy's cost for ok members only, the best
                # checkpoint's whatever became of the member after it.
                "cost": costs[m] if bool(agent.active[m]) else None,
                "cost_best": best_costs[m] if has_best[m] else None} for m in range(k)]
    return member_records(
        spec.member_seeds, [bool(a) for a in agent.active], agent.reasons, curve, metrics,
        train_seconds=train_seconds, eval_seconds=eval_seconds, n_params=agent.model.n_params(), device=str(device),
        eval_return=eval_returns,
        # skrl's best_agent: a run that diverged after its best checkpoint still has one.
        eval_return_best=[best_returns[m] if has_best[m] else None for m in range(k)])


def read_checkpoint(path: str, which: str | None = "final", on_cpu: bool = False) -> tuple[RunSpec, dict, str]:
    """(spec, state, which) of a checkpoint written by :func:`train`:
    ``which`` final | best, or None for the best where the run kept one, else
    the final policy; ``state`` holds the model's and the scalers' state dicts.
    ``on_cpu``: the spec moved to the CPU (a run made on MuJoCo Warp then on
    the CPU backend: the same policy, float64 physics). CheckpointError (one
    line) for a file that is not such a checkpoint, or whose spec cannot run
    here (runners.validation.check_spec: another task, a CUDA run on a machine
    without CUDA, a value this version does not accept)."""
    if which not in ("final", "best", None):
        raise ValueError(f"which: '{which}'; allowed: final, best")
    saved = load_plain(path)
    if not isinstance(saved, dict) or not isinstance(saved.get("spec"), dict) or "model" not in saved:
        raise CheckpointError(f"{path}: not a policy checkpoint of runners.rl.train (no spec and model)")
    try:
        spec = RunSpec.from_dict(saved["spec"])
    except (KeyError, TypeError) as e:
        raise CheckpointError(f"{path}: its spec is not one this version reads ({e.args[0] if e.args else e})") from e
    spec.checkpoint = spec.resume = ""  # evaluating writes neither
    if on_cpu:
        spec.device = "cpu"
        if spec.task_options.get("backend") == "warp":
            spec.task_options = {k: v for k, v in spec.task_options.items()
                                 if k not in ("backend", "warp_device", "nconmax", "njmax")}
    if spec.task not in RL_TASKS:
        raise CheckpointError(f"{path}: a checkpoint of task {spec.task!r}; allowed: a policy of an RL task "
                              f"({', '.join(RL_TASKS)})")
    try:
        check_spec(spec)
    except SpecError as e:
        hint = "; evaluate it with device=cpu" if spec.device.startswith("cuda") else ""
        raise CheckpointError(f"{path}: its spec cannot run here ({e}){hint}") from e
    if which is None:
        which = "best" if saved.get("best") is not None else "final"
    state = saved if which == "final" else saved.get("best")
    if state is None:
        raise ValueError(f"{path} holds no best checkpoint (the run had none, or ppo.checkpoint_interval=0)")
    if not isinstance(state, dict) or not all(isinstance(state.get(part), dict) for part in AGENT_PARTS):
        raise CheckpointError(f"{path}: its {which} policy lacks {', '.join(AGENT_PARTS)}")
    return spec, state, which


RL_TASKS = tuple(name for name, task in REGISTRY.items() if task.env)
"""The tasks whose jobs write policy checkpoints (those with an environment)."""

AGENT_PARTS = ("model", "obs_scaler", "value_scaler")
"""What a policy checkpoint holds of its agent: the state dicts restored."""


def restore_agent(spec: RunSpec, state: dict, device: torch.device, path: str = "checkpoint") -> PPO:
    """The agent of ``spec`` on ``device`` with a checkpoint's model and scalers;
    CheckpointError where the weights do not fit the network the spec describes."""
    env = make_env(spec.task, spec.member_seeds, 1, device, **spec.task_options)
    agent = build_agent(spec, env.obs_dim, env.act_dim, device)
    try:
        agent.load_state_dicts({part: state[part] for part in AGENT_PARTS})
    except (RuntimeError, KeyError, ValueError) as e:
        first = str(e).strip().splitlines()
        raise CheckpointError(f"{path}: its weights do not fit the {spec.net} "
                              f"{spec.topology} of task {spec.task} its spec describes "
                              f"({first[-1].strip()[:200] if first else type(e).__name__})") from e
    return agent


def evaluate_checkpoint(path: str, which: str = "final", eval_envs: int = 0, on_cpu: bool = False) -> list[float]:
    """Re-evaluate a checkpoint written by :func:`train` (``spec.checkpoint``):
    model and scalers restored, the same evaluation as the run's. Returns the
    mean evaluation return per seed; with the run's own env count it equals the
    recorded ``eval_return`` (``which="best"``: ``eval_return_best``) exactly.
    ``eval_envs`` > 0 evaluates on that many environments instead; ``on_cpu``:
    on the CPU, whatever device the run trained on (:func:`read_checkpoint`)."""
    return measure_checkpoint(path, which, eval_envs, count=False, on_cpu=on_cpu)[0]


def measure_checkpoint(path: str, which: str = "final", eval_envs: int = 0, count: bool = True,
                       on_cpu: bool = False) -> tuple[list[float], list[dict | None]]:
    """:func:`evaluate_checkpoint`'s returns and, with ``count``, what each
    seed's policy cost per action over those episodes (the run's
    ``metrics.cost``, or ``cost_best``; docs/energy.md), else Nones."""
    spec, state, _ = read_checkpoint(path, which, on_cpu)
    if eval_envs > 0:
        spec.ppo.eval_envs = eval_envs
    spec.energy.count = count
    device = torch.device(spec.device)
    return evaluate(restore_agent(spec, state, device, path), spec, device)


def evaluate(agent: PPO, spec: RunSpec, device: torch.device) -> tuple[list[float], list[dict | None]]:
    """Mean evaluation return per member of the agent's current policy, on a
    fresh set of evaluation envs (member seeds + EVAL_SEED_OFFSET: the same
    initial states on every call), and per member its cost per action over
    those episodes (``runners.inference_cost``; Nones unless ``spec.energy.count``)."""
    cfg = spec.ppo
    env = make_env(spec.task, [s + EVAL_SEED_OFFSET for s in spec.member_seeds], cfg.eval_envs or cfg.envs,
                   device, **spec.task_options)
    if not spec.energy.count:
        returns = agent.evaluate(env).tolist()
        synchronize(device)
        return returns, [None] * len(spec.member_seeds)
    with InferenceCounter(agent.model) as counter:
        returns = agent.evaluate(env, counter).tolist()
    synchronize(device)
    return returns, counter.summary(spec.energy)
