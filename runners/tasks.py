"""The task registry: name -> batched-environment factory.

Each factory is ``make(seeds, envs, device, **options) -> BatchedEnv``
(runners/envs/base.py). Modules are imported on first use so that Cartpole
needs no MuJoCo.
"""
from __future__ import annotations

import dataclasses
import importlib

RL_TASKS = {
    "cartpole": "runners.envs.cartpole",
    "ant": "runners.envs.ant",
    "ant_v4": "runners.envs.ant_v4",
}
TASKS = (*RL_TASKS, "tracking")

MUJOCO_OPTIONS = ("max_episode_steps", "backend", "nthread", "dtype", "warp_device", "nconmax", "njmax")
"""The options of the MuJoCo tasks: the episode length and MujocoEnv's backend arguments."""


def option_names(task: str) -> tuple[str, ...]:
    """The ``task.options`` keys (RunSpec.task_options) a task accepts: its schema's fields."""
    if task == "cartpole":
        from .envs.cartpole import CartpoleParams

        return tuple(f.name for f in dataclasses.fields(CartpoleParams))
    if task == "tracking":
        from .tracking import TrackingOptions

        return tuple(f.name for f in dataclasses.fields(TrackingOptions))
    if task in RL_TASKS:
        return MUJOCO_OPTIONS
    raise ValueError(f"unknown task '{task}'; allowed: {', '.join(TASKS)}")


def check_options(task: str, options: dict) -> None:
    """ValueError naming the first option ``task`` does not accept, and what it accepts."""
    allowed = option_names(task)
    for key in sorted(options):
        if key not in allowed:
            raise ValueError(f"task.options.{key}: unknown option of task {task}; allowed: {', '.join(allowed)}")


def make_env(task: str, seeds: list[int], envs: int, device="cpu", **options):
    """Build the batched env of an RL task for the given member seeds."""
    if task not in RL_TASKS:
        raise ValueError(f"unknown task '{task}'; allowed: {', '.join(RL_TASKS)}")
    return importlib.import_module(RL_TASKS[task]).make(seeds, envs, device, **options)
