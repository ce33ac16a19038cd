"""Wall-time measurement of device work."""
from __future__ import annotations

import torch


def synchronize(device: torch.device) -> None:
    """Wait for the queued work of ``device`` (CUDA runs asynchronously), so a
    clock read afterwards times the work itself; a no-op on the CPU."""
    if device.type == "cuda":
        torch.cuda.synchronize(device)
