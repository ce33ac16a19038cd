"""What every benchmark prints with its numbers: the machine, the threads and
the load it ran under (timings on shared cores are only comparable within one run)."""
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
