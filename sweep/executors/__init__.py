"""Where job attempts run: a local pool of worker processes (local.py), Ray
(ray.py), or Slurm through submitit (slurm.py). All three run
:func:`sweep.worker.execute`, enforce ``executor.timeout_min`` themselves and
answer with the same :class:`~sweep.executors.base.Event` s, so the ledger and
the retry rules are the dispatch loop's alone (base.py has the contract)."""
from __future__ import annotations

import logging
from pathlib import Path

from sweep.config import SweepConfig, cores
from sweep.executors.base import Event, Placement, placement

log = logging.getLogger("sweep")

__all__ = ["Event", "Placement", "make", "placement"]


def make(cfg: SweepConfig, sweep_dir: Path, n_jobs: int):
    """The executor named by cfg.executor.name."""
    place = placement(cfg, n_jobs)
    if cfg.executor.name == "local":
        from sweep.executors.local import LocalPool

        if place.workers * place.threads > cores():
            log.warning("executor: %d workers x %d threads > %d cores: oversubscribed",
                        place.workers, place.threads, cores())
        return LocalPool(place, poll_seconds=cfg.executor.poll_seconds or 1.0)
    if cfg.executor.name == "ray":
        from sweep.executors.ray import RayExecutor

        return RayExecutor(cfg, place)
    from sweep.executors.slurm import SubmititExecutor

    return SubmititExecutor(cfg, place, sweep_dir)
