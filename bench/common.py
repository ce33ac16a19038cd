"""What every benchmark prints with its numbers: the machine, the threads and
the load it ran under (timings on shared cores are only comparable within one run),
and the interleaved timing that makes arms of one run comparable."""
from __future__ import annotations

import os
import platform
import time


def machine_line(threads: int | None = None) -> str:
    import torch

    load = os.getloadavg()
    return (f"machine: {platform.node()} {platform.machine()} cores={os.cpu_count()} "
            f"torch={torch.__version__} threads={threads or torch.get_num_threads()} "
            f"load(1m)={load[0]:.2f} date={time.strftime('%Y-%m-%d %H:%M')}")


def set_threads(threads: int) -> None:
    import torch

    torch.set_num_threads(threads)
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def op_counter():
    """A dispatch mode counting, in ``.ops``, the ATen ops dispatched below
    autograd (forward and backward) while it is entered. Made on call, so
    that importing this module loads no torch (a script pins the numerics
    by importing ``runners`` first)."""
    from torch.utils._python_dispatch import TorchDispatchMode

    class OpCounter(TorchDispatchMode):
        def __init__(self):
            super().__init__()
            self.ops = 0

        def __torch_dispatch__(self, func, types, args=(), kwargs=None):
            self.ops += 1
            return func(*args, **(kwargs or {}))

    return OpCounter()


def ppo_overrides(ap, items: list[str], flag: str) -> dict:
    """``KEY=VALUE`` items (values as YAML) as ppo settings; an unknown key or
    a missing value exits 2 through ``ap`` naming ``flag``."""
    import yaml

    from runners.spec import PPOConfig

    out = {}
    for item in items:
        key, _, value = item.partition("=")
        if not value or key not in PPOConfig.__dataclass_fields__:
            ap.exit(2, f"{flag}: '{item}'; allowed: KEY=VALUE with KEY a ppo setting (runners/spec.py PPOConfig)\n")
        out[key] = yaml.safe_load(value)
    return out


def fastest(arms: dict, reps: int) -> dict[str, float]:
    """Minimum CPU seconds of each arm (a call with no arguments) over ``reps`` calls after one
    warm-up call each, the arms interleaved so that a change of load falls on all of them alike."""
    best = {k: float("inf") for k in arms}
    for f in arms.values():
        f()
    for _ in range(reps):
        for k, f in arms.items():
            c = time.process_time()
            f()
            best[k] = min(best[k], time.process_time() - c)
    return best
