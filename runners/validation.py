"""The one check of a job spec (:func:`check_spec`): everything a
:class:`~runners.spec.RunSpec` must satisfy before a job trains, as one
``SpecError`` line naming the key and what is allowed.

Three callers share it, so a value is refused the same way wherever it comes
from: ``python -m runners`` (before anything trains or is written), the
sweep's validation (``sweep/validation.py``, once per network type and topology
of the grid, before any job runs) and :func:`runners.run_group` (a spec
built by hand). Checked, in order: every field's type, every declared range
(``spec.within``: the PPO, SNN and PopSAN sections and the spec's own
fields), the task and its network types, the topology, the member seeds, the
device, the constraints between PPO's fields, the sizes a job can hold, the
task's options (names, types, ranges, and the task's own rules) and the
folders a checkpoint is written into.

No torch here: a device string is only handed to torch when it names CUDA.
"""
from __future__ import annotations

import dataclasses
import os
import re
import types
import typing
from pathlib import Path
from typing import Any

from . import c_compiler, tasks
from .spec import EVAL_SEED_OFFSET, RESETS, SURROGATES, VALUE_SCALER_UPDATES, RunSpec, check_ranges, dataclass_from_dict

MAX_SAMPLES = 2 ** 31
"""Most environment steps one rollout holds over all members (envs x rollouts
x members), and most evaluation environments over all members: beyond that a
rollout's tensors cannot be indexed with 32-bit offsets, and no machine this
runs on holds its buffers (2^31 Cartpole samples are ~100 GB)."""

MAX_SEED = EVAL_SEED_OFFSET - 1
"""Largest member seed: seed + EVAL_SEED_OFFSET seeds a member's evaluation
envs, so a larger seed would train on another seed's evaluation episodes."""

DEVICE = re.compile(r"cpu|cuda(:\d+)?")


class SpecError(ValueError):
    """A job spec that cannot run: one line, ``key: value; allowed: ...``."""


def check_spec(spec: RunSpec, names: dict[str, str] | None = None, options: bool = True) -> None:
    """Raise :class:`SpecError` for the first problem of ``spec``.

    ``names`` renames the spec's top-level keys in messages for a caller that
    calls them otherwise (the sweep: ``task_options`` -> ``task.options``);
    ``options=False`` leaves ``task_options`` to a custom runner, whose own
    options they are."""
    name = (names or {}).get
    try:
        check_types(spec)
        check_ranges(spec)
    except ValueError as e:
        key, _, rest = str(e).partition(":")
        top, dot, leaf = key.partition(".")
        raise SpecError(f"{name(top, top)}{dot}{leaf}:{rest}") from None
    if spec.task not in tasks.REGISTRY:
        raise SpecError(f"{name('task', 'task')}: unknown value {spec.task!r}; allowed: {', '.join(tasks.REGISTRY)}")
    task = tasks.get(spec.task)
    if spec.net not in task.nets:
        raise SpecError(f"{name('net', 'net')}: {spec.net!r}; allowed for task {spec.task}: {', '.join(task.nets)}")
    _check_topology(spec.topology, name("topology", "topology"))
    _check_seeds(spec.member_seeds, name("member_seeds", "member_seeds"))
    check_device(spec.device, name("device", "device"))
    check_settings(spec, name)
    if options:
        check_task_options(spec, name("task_options", "task_options"))
    if spec.checkpoint:  # (the resume prefix's folder is made by runners/resume.py)
        _check_parent(spec.checkpoint, name("checkpoint", "checkpoint"))


def check_settings(spec: RunSpec, name=lambda k, d: d) -> None:
    """The rules between the setting sections' fields (each field's own range is checked already)."""
    p = spec.ppo
    if p.rollouts % p.bptt:
        raise SpecError(f"ppo.bptt: {p.bptt}; allowed: a divisor of ppo.rollouts={p.rollouts}")
    sequences = p.envs * (p.rollouts // p.bptt)
    if sequences % p.mini_batches:
        raise SpecError(f"ppo.mini_batches: {p.mini_batches}; allowed: a divisor of the {sequences} "
                        f"sequences per rollout (ppo.envs x ppo.rollouts / ppo.bptt)")
    if p.lr_min > p.lr_max:
        raise SpecError(f"ppo.lr_min: {p.lr_min}; allowed: <= ppo.lr_max={p.lr_max}")
    if p.checkpoint_interval % p.rollouts:
        raise SpecError(f"ppo.checkpoint_interval: {p.checkpoint_interval} env steps; allowed: 0 or a "
                        f"multiple of ppo.rollouts={p.rollouts} (checkpoints fall right after an update)")
    _choice("ppo.value_scaler_update", p.value_scaler_update, VALUE_SCALER_UPDATES)
    if p.critic_learning_rate > 0 and spec.net not in tasks.SEPARATE_CRITIC:
        raise SpecError(f"ppo.critic_learning_rate: {p.critic_learning_rate} for {name('net', 'net')} "
                        f"{spec.net}; allowed: 0 (its actor and critic share a trunk), or a net with a "
                        f"critic of its own ({', '.join(tasks.SEPARATE_CRITIC)})")
    members = len(spec.member_seeds)
    for key, per_member in (("ppo.envs x ppo.rollouts", p.envs * p.rollouts), ("ppo.eval_envs", p.eval_envs)):
        if per_member * members > MAX_SAMPLES:
            raise SpecError(f"{key}: {per_member} per member x {members} members = {per_member * members}; "
                            f"allowed: at most {MAX_SAMPLES} in all (one job's buffers)")
    if p.fused_layer and spec.device == "cpu":
        # The kernel is compiled on first use (runners/fused_layer.py): without a
        # compiler every job would fail at its first step, so refuse it here.
        if not c_compiler.found():
            raise SpecError(f"ppo.fused_layer: true; allowed: false on this machine, where no C compiler "
                            f"({(c_compiler.command() or ['cc'])[0]}, or $CC) is found to build its kernel")
    _choice("snn.surrogate", spec.snn.surrogate, SURROGATES)
    _choice("snn.reset", spec.snn.reset, RESETS)
    if any(w < 1 for w in spec.popsan.critic):
        raise SpecError(f"popsan.critic: {list(spec.popsan.critic)}; allowed: hidden widths >= 1, "
                        "or [] for the actor's")


def check_task_options(spec: RunSpec, key: str = "task_options") -> None:
    """The task's options: known names, their types and ranges (the task's
    schema, :attr:`runners.tasks.Task.options`), then the task's own rules
    between them and the rest of the spec (:attr:`runners.tasks.Task.check`)."""
    task = tasks.get(spec.task)
    schema = tasks.resolve(task.options)
    allowed = tasks.option_names(spec.task)
    for option in sorted(spec.task_options):
        if option not in allowed:
            raise SpecError(f"{key}.{option}: unknown option of task {spec.task}; allowed: {', '.join(allowed)}")
    if dataclasses.is_dataclass(schema):
        values = dataclass_from_dict(schema, dict(spec.task_options))
        try:
            check_types(values, f"{key}.")
            check_ranges(values, f"{key}.")
        except ValueError as e:
            raise SpecError(str(e)) from None
    if task.check:
        try:
            tasks.resolve(task.check)(spec)
        except ValueError as e:
            text = str(e)  # the task's rules name its options as the sweep does
            raise SpecError(f"{key}.{text[len('task.options.'):]}" if text.startswith("task.options.")
                            else text) from None


def check_device(device: str, key: str = "device") -> None:
    """cpu | cuda | cuda:N, and CUDA only where a CUDA device is visible."""
    if not isinstance(device, str) or not DEVICE.fullmatch(device):
        raise SpecError(f"{key}: {device!r}; allowed: cpu, cuda, cuda:N")
    if device.startswith("cuda"):
        import torch

        if not torch.cuda.is_available():
            raise SpecError(f"{key}: '{device}' but no CUDA device is visible here; allowed: cpu")
        index = int(device.partition(":")[2] or 0)
        if index >= torch.cuda.device_count():
            raise SpecError(f"{key}: '{device}'; allowed: cuda:0 to cuda:{torch.cuda.device_count() - 1} here")


def _check_topology(topology, key: str) -> None:
    if not topology or any(w < 1 for w in topology):
        raise SpecError(f"{key}: {list(topology)}; allowed: a non-empty list of hidden widths >= 1, e.g. [64, 64]")


def _check_seeds(seeds, key: str) -> None:
    if not seeds:
        raise SpecError(f"{key}: []; allowed: one seed or more, e.g. [0, 1, 2]")
    bad = [s for s in seeds if not 0 <= s <= MAX_SEED]
    if bad:
        raise SpecError(f"{key}: {bad[0]}; allowed: seeds within [0, {MAX_SEED}] (seed + {EVAL_SEED_OFFSET} "
                        "seeds the evaluation envs)")
    if len(set(seeds)) != len(seeds):
        twice = next(s for s in seeds if seeds.count(s) > 1)
        raise SpecError(f"{key}: {list(seeds)} has seed {twice} twice; allowed: distinct seeds "
                        "(two members of one seed train the same run twice)")


def _check_parent(path: str, key: str) -> None:
    """A checkpoint's folder must exist and be writable: found now, not after training."""
    parent = Path(path).parent
    if not parent.is_dir():
        raise SpecError(f"{key}: {path}; allowed: a path in an existing folder ({parent} is not one)")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise SpecError(f"{key}: {path}; allowed: a path in a writable folder ({parent} is not writable)")
    if Path(path).is_dir():
        raise SpecError(f"{key}: {path} is a folder; allowed: a file path")


def _choice(key: str, value, allowed) -> None:
    if value not in allowed:
        raise SpecError(f"{key}: {value!r}; allowed: {', '.join(allowed)}")


# ---------------------------------------------------------------- types

def check_types(obj, prefix: str = "") -> None:
    """ValueError('key: value; allowed: TYPE') for the first field of ``obj``
    (a dataclass, nested ones included) whose value is not of its annotated
    type: an int where an int is declared (not a bool, not 2.5), a number
    where a float is, a list of ints where ``list[int]``, and so on. A value
    from a command line or a YAML file may be any of these."""
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        value, kind = getattr(obj, f.name), hints[f.name]
        if isinstance(kind, type) and dataclasses.is_dataclass(kind):
            if not dataclasses.is_dataclass(value):
                raise ValueError(f"{prefix}{f.name}: {value!r}; allowed: a mapping of {kind.__name__}'s fields")
            check_types(value, f"{prefix}{f.name}.")
        elif not fits(value, kind):
            raise ValueError(f"{prefix}{f.name}: {value!r}; allowed: {describe_type(kind)}")


def fits(value, kind) -> bool:
    """Whether ``value`` is of type ``kind`` (bool, int, float, str, list[X],
    dict, X | None, Any); an int counts as a float, a bool as neither."""
    origin, args = typing.get_origin(kind), typing.get_args(kind)
    if kind is Any:
        return True
    if origin in (typing.Union, types.UnionType):
        return any(fits(value, a) for a in args)
    if kind is type(None):
        return value is None
    if kind is bool:
        return isinstance(value, bool)
    if kind is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if kind is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind is str:
        return isinstance(value, str)
    if origin in (list, tuple):
        return isinstance(value, (list, tuple)) and all(fits(v, args[0]) for v in value) if args \
            else isinstance(value, (list, tuple))
    if origin is dict or kind is dict:
        return isinstance(value, dict)
    return True


def describe_type(kind) -> str:
    """int -> 'an integer'; list[int] -> 'a list of integers'; float | None -> 'a number or None'."""
    origin, args = typing.get_origin(kind), typing.get_args(kind)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(describe_type(a) for a in args)
    if origin in (list, tuple) and args:
        return "a list of " + {int: "integers", float: "numbers", str: "strings"}.get(args[0], str(args[0]))
    return {bool: "true or false", int: "an integer", float: "a number", str: "a string",
            type(None): "None", dict: "a mapping"}.get(kind, getattr(kind, "__name__", str(kind)))
