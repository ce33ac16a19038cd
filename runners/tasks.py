"""The task registry: name -> batched-environment factory.

Each factory is ``make(seeds, envs, device, **options) -> BatchedEnv``
(runners/envs/base.py). Modules are imported on first use so that Cartpole
needs no MuJoCo.
"""
from __future__ import annotations

import importlib

RL_TASKS = {
    "cartpole": "runners.envs.cartpole",
    "ant": "runners.envs.ant",
    "ant_v4": "runners.envs.ant_v4",
}
TASKS = (*RL_TASKS, "tracking")


def make_env(task: str, seeds: list[int], envs: int, device="cpu", **options):
    """Build the batched env of an RL task for the given member seeds."""
    if task not in RL_TASKS:
        raise ValueError(f"unknown task '{task}'; allowed: {', '.join(RL_TASKS)}")
    return importlib.import_module(RL_TASKS[task]).make(seeds, envs, device, **options)
