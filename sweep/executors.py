"""Where job attempts run: a local pool of worker processes, Ray, or Slurm
through submitit. All three run :func:`sweep.worker.execute` and answer the
driver with the same :class:`Event` s, so the ledger and the retry rules are
the driver's alone.

An executor has five calls: ``free()`` (how many more attempts it takes now),
``submit(attempt)`` (fills in the attempt's device and threads, returns a
worker label), ``poll(timeout)`` (events since the last poll), ``cancel(job_id)``
(stop an attempt past ``executor.timeout_min``; nothing more is reported for
it; returns its worker label) and ``close()``. The driver enforces the time
limit of local and Ray attempts; Slurm enforces its own, so submitit has no
``cancel``.
"""
from __future__ import annotations

import logging
import math
import multiprocessing as mp
import multiprocessing.connection
import os
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sweep.config import SweepConfig, cores
from sweep.provenance import REPO_ROOT
from sweep.worker import Attempt, execute_captured, serve

log = logging.getLogger("sweep")


@dataclass
class Event:
    """What an executor reports about one attempt."""

    kind: str
    """done | error (the job raised) | died (its worker process ended) | progress
    | pruned (a search trial stopped itself; ``error`` says why) | timed_out
    (made by the driver when it cancels an attempt past its time limit)."""
    job_id: str
    records: list[dict] | None = None
    """kind=done: the runner's records, one per member seed."""
    worker: str = ""
    error: str = ""
    """kind=error: the traceback; kind=died: how the worker ended."""
    payload: Any = None
    """kind=progress: the runner's on_update arguments."""


@dataclass
class Placement:
    """How many attempts run at once, with how many threads, on which devices."""

    workers: int
    threads: int
    devices: list[str] = field(default_factory=list)
    """One device per worker slot."""

    def describe(self, name: str) -> str:
        devs = sorted(set(self.devices))
        return (f"{name}: {self.workers} worker{'s' * (self.workers != 1)} x {self.threads} "
                f"thread{'s' * (self.threads != 1)}, {', '.join(devs)}")


def placement(cfg: SweepConfig, n_jobs: int) -> Placement:
    """Workers, threads and devices for this sweep on this machine."""
    ex = cfg.executor
    if ex.name == "local":
        if cfg.device.startswith("cuda"):
            import torch

            if ":" in cfg.device:
                gpus = [cfg.device]
            else:
                gpus = [f"cuda:{i}" for i in range(ex.gpus or torch.cuda.device_count())]
            workers = ex.workers or len(gpus) * ex.jobs_per_gpu
            devices = [gpus[(i // ex.jobs_per_gpu) % len(gpus)] for i in range(workers)]
        else:
            workers = ex.workers or cores()
            devices = ["cpu"] * workers
        workers = max(1, min(workers, n_jobs))  # no idle processes for a small sweep
        devices = devices[:workers]
        # threads = cores / workers, so the workers never oversubscribe the CPU
        threads = ex.threads_per_worker or max(1, cores() // workers)
        return Placement(workers, threads, devices)
    threads = ex.threads_per_worker or 1
    device = "cuda" if cfg.device.startswith("cuda") else "cpu"
    return Placement(ex.workers, threads, [device])


def make(cfg: SweepConfig, sweep_dir: Path, n_jobs: int):
    """The executor named by cfg.executor.name."""
    place = placement(cfg, n_jobs)
    if cfg.executor.name == "local":
        if place.workers * place.threads > cores():
            log.warning("executor: %d workers x %d threads > %d cores: oversubscribed",
                        place.workers, place.threads, cores())
        return LocalPool(place, poll_seconds=cfg.executor.poll_seconds or 1.0)
    if cfg.executor.name == "ray":
        return RayExecutor(cfg, place)
    return SubmititExecutor(cfg, place, sweep_dir)


# ---------------------------------------------------------------- local

@dataclass
class _Slot:
    index: int
    device: str
    proc: Any = None
    conn: Any = None
    job_id: str | None = None


class LocalPool:
    """Worker processes on this machine (spawn: no forked torch/CUDA state).

    Each worker owns a pipe; a worker that dies (segfault, OOM kill, SIGKILL)
    is seen through its process sentinel, reported as ``died`` for the job it
    held, and replaced."""

    MAX_IDLE_DEATHS = 3
    """Workers that die holding no job, in a row, before the pool gives up
    (a worker that cannot even start would otherwise respawn forever)."""

    reports_start = True
    """Its workers send a ``started`` event when the runner starts, the moment
    ``executor.timeout_min`` counts from."""

    def __init__(self, place: Placement, poll_seconds: float = 1.0, progress_seconds: float = 1.0):
        self.place = place
        self.poll_seconds = poll_seconds
        self.progress_seconds = progress_seconds
        self.ctx = mp.get_context("spawn")
        self.slots = [_Slot(i, d) for i, d in enumerate(place.devices)]
        self.idle_deaths = 0
        for slot in self.slots:
            self._start(slot)

    def _start(self, slot: _Slot) -> None:
        parent, child = self.ctx.Pipe()
        # A spawned child copies os.environ at start: the thread counts must be
        # in place before it imports torch (OpenMP reads them once).
        saved = {k: os.environ.get(k) for k in _THREAD_VARS}
        os.environ.update({k: str(self.place.threads) for k in _THREAD_VARS})
        try:
            slot.proc = self.ctx.Process(target=serve, args=(child, os.getpid(), self.progress_seconds),
                                         name=f"sweep-worker-{slot.index}", daemon=True)
            slot.proc.start()
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        child.close()
        slot.conn, slot.job_id = parent, None

    def free(self) -> int:
        return sum(s.job_id is None for s in self.slots)

    def submit(self, attempt: Attempt) -> str:
        slot = next(s for s in self.slots if s.job_id is None)
        attempt.spec["device"] = slot.device
        attempt.spec["threads"] = self.place.threads
        slot.job_id = attempt.job_id
        try:
            slot.conn.send(attempt)
        except (BrokenPipeError, OSError):
            pass  # it died: poll() sees the sentinel and reports the job
        return f"local:{slot.index}:{slot.proc.pid}"

    def cancel(self, job_id: str) -> str:
        """Kill the worker holding ``job_id`` and start a fresh one in its slot."""
        slot = next(s for s in self.slots if s.job_id == job_id)
        label = f"local:{slot.index}:{slot.proc.pid}"
        slot.proc.kill()
        slot.proc.join()
        slot.conn.close()
        self._start(slot)
        return label

    def poll(self, timeout: float | None = None) -> list[Event]:
        timeout = self.poll_seconds if timeout is None else timeout
        waitables = [s.conn for s in self.slots] + [s.proc.sentinel for s in self.slots]
        mp.connection.wait(waitables, timeout)
        events: list[Event] = []
        for slot in self.slots:
            events += self._drain(slot)
            if not slot.proc.is_alive():
                events += self._drain(slot)  # a result sent just before exiting
                slot.proc.join()
                how = _exit_text(slot.proc.exitcode)
                label = f"local:{slot.index}:{slot.proc.pid}"
                if slot.job_id is not None:
                    events.append(Event("died", slot.job_id, worker=label,
                                        error=f"worker {label} {how} while running the job"))
                    self.idle_deaths = 0
                else:
                    self.idle_deaths += 1
                    log.warning("worker %s %s while idle", label, how)
                    if self.idle_deaths >= self.MAX_IDLE_DEATHS:
                        raise RuntimeError(f"workers keep dying before taking a job (last: {how}); "
                                           "see sweep.log")
                slot.conn.close()
                self._start(slot)
        return events

    def _drain(self, slot: _Slot) -> list[Event]:
        events = []
        try:
            while slot.conn.poll():
                msg = slot.conn.recv()
                kind, job_id = msg[0], msg[1]
                if kind == "progress":
                    events.append(Event("progress", job_id, payload=msg[2]))
                    continue
                if kind == "started":
                    events.append(Event("started", job_id))
                    continue
                if kind == "done":
                    events.append(Event("done", job_id, records=msg[2], worker=msg[3]))
                else:  # error or pruned
                    events.append(Event(kind, job_id, error=msg[2],
                                        worker=f"local:{slot.index}:{slot.proc.pid}"))
                slot.job_id = None
        except (EOFError, OSError):
            pass  # the worker is gone; the sentinel check reports it
        return events

    def close(self) -> None:
        for slot in self.slots:
            try:
                slot.conn.send(None)
            except (BrokenPipeError, OSError):
                pass
        # Idle workers hold no state worth a slow interpreter teardown (torch's
        # can take seconds): a short grace, then kill. Busy ones are killed now.
        deadline = time.monotonic() + 0.5
        for slot in self.slots:
            if slot.job_id is not None:
                slot.proc.kill()
            slot.proc.join(max(0.0, deadline - time.monotonic()))
            if slot.proc.is_alive():
                slot.proc.kill()
                slot.proc.join()


_THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


def _exit_text(code: int | None) -> str:
    if code is not None and code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        hint = " (killed: by a user, or by the out-of-memory killer)" if name == "SIGKILL" else ""
        return f"died of {name}{hint}"
    return f"exited with code {code}"


# ---------------------------------------------------------------- ray, slurm

class _Remote:
    """What the cluster executors share: a fixed number of attempts in flight,
    one device kind and thread count for all of them."""

    reports_start = False
    """No ``started`` event: a time limit counts from submission."""

    def __init__(self, place: Placement, capacity: int):
        self.threads = place.threads
        self.device = place.devices[0]
        self.capacity = capacity
        self.inflight: dict[Any, Any] = {}

    def free(self) -> int:
        return self.capacity - len(self.inflight)

    def _place(self, attempt: Attempt) -> None:
        attempt.spec["device"] = self.device
        attempt.spec["threads"] = self.threads


class RayExecutor(_Remote):
    """Ray tasks on a local instance or an existing cluster. Ray's own retries
    are off (max_retries=0): the driver's retry rules apply to every executor."""

    def __init__(self, cfg: SweepConfig, place: Placement):
        import ray

        self.ray = ray
        ex = cfg.executor
        env = {"PYTHONPATH": os.pathsep.join(p for p in (str(REPO_ROOT), os.getcwd(),
                                                          os.environ.get("PYTHONPATH", "")) if p)}
        env.update({k: str(place.threads) for k in _THREAD_VARS})
        if not ray.is_initialized():
            ray.init(address=ex.address or None, include_dashboard=False, log_to_driver=False,
                     runtime_env={"env_vars": env}, logging_level=logging.WARNING)
        super().__init__(place, place.workers or max(
            1, int(ray.cluster_resources().get("CPU", 1) // place.threads)))
        gpu = 1.0 / ex.jobs_per_gpu if self.device == "cuda" else 0
        self.remote = ray.remote(_ray_execute).options(num_cpus=place.threads, num_gpus=gpu,
                                                       max_retries=0, retry_exceptions=False)
        self.poll_seconds = ex.poll_seconds or 0.5

    def submit(self, attempt: Attempt) -> str:
        self._place(attempt)
        self.inflight[self.remote.remote(attempt)] = attempt.job_id
        return "ray"

    def poll(self, timeout: float | None = None) -> list[Event]:
        ray = self.ray
        if not self.inflight:
            return []
        timeout = self.poll_seconds if timeout is None else timeout
        refs = list(self.inflight)
        ready, _ = ray.wait(refs, num_returns=1, timeout=timeout)
        if ready:
            ready, _ = ray.wait(refs, num_returns=len(refs), timeout=0)
        events = []
        for ref in ready:
            job_id = self.inflight.pop(ref)
            try:
                events.append(_event(job_id, ray.get(ref), "ray"))
            except ray.exceptions.RayError as e:  # worker or node died, out of memory, ...
                events.append(Event("died", job_id, error=f"{type(e).__name__}: {e}", worker="ray"))
        return events

    def cancel(self, job_id: str) -> str:
        ref = next(r for r, j in self.inflight.items() if j == job_id)
        self.ray.cancel(ref, force=True)   # force: kills the worker process running it
        del self.inflight[ref]
        return "ray"

    def close(self) -> None:
        for ref in self.inflight:
            self.ray.cancel(ref, force=True)
        self.inflight.clear()
        self.ray.shutdown()


def _ray_execute(attempt: Attempt):
    return execute_captured(attempt)


def _event(job_id: str, outcome: tuple, worker: str) -> Event:
    """An Event from execute_captured's return value."""
    if outcome[0] == "done":
        return Event("done", job_id, records=outcome[1], worker=outcome[2])
    return Event(outcome[0], job_id, error=outcome[1], worker=worker)  # error or pruned


class SubmititExecutor(_Remote):
    """Slurm jobs through submitit (cluster=local: subprocesses on this machine,
    the same code path, used by the tests)."""

    def __init__(self, cfg: SweepConfig, place: Placement, sweep_dir: Path):
        import submitit

        self.submitit = submitit
        ex = cfg.executor
        self.executor = submitit.AutoExecutor(folder=str(sweep_dir / "submitit" / "%j"), cluster=ex.cluster)
        params = {"timeout_min": math.ceil(ex.timeout_min), "cpus_per_task": place.threads,
                  "name": f"sweep-{cfg.name}"}
        if place.devices[0] == "cuda":
            params["gpus_per_node"] = 1
        if ex.partition:
            params["slurm_partition"] = ex.partition
        params.update({f"slurm_{k}": v for k, v in ex.slurm.items()})
        self.executor.update_parameters(**params)
        super().__init__(place, place.workers or 64)
        self.poll_seconds = ex.poll_seconds or (0.5 if ex.cluster != "slurm" else 30.0)

    def submit(self, attempt: Attempt) -> str:
        self._place(attempt)
        job = self.executor.submit(execute_captured, attempt)
        self.inflight[attempt.job_id] = job
        return f"submitit:{job.job_id}"

    def poll(self, timeout: float | None = None) -> list[Event]:
        from submitit.core.utils import FailedJobError, UncompletedJobError

        timeout = self.poll_seconds if timeout is None else timeout
        deadline = time.monotonic() + timeout
        events = []
        while True:
            for job_id, job in list(self.inflight.items()):
                if not job.done():
                    continue
                del self.inflight[job_id]
                worker = f"submitit:{job.job_id}"
                try:
                    events.append(_event(job_id, job.result(), worker))
                except (FailedJobError, UncompletedJobError) as e:  # killed, timed out, node failure
                    events.append(Event("died", job_id, error=str(e), worker=worker))
                except Exception as e:  # e.g. an unreadable result pickle
                    events.append(Event("died", job_id, error=f"{type(e).__name__}: {e}", worker=worker))
            if events or not self.inflight or time.monotonic() >= deadline:
                return events
            time.sleep(min(1.0, self.poll_seconds))  # submitit caches sacct calls itself

    def close(self) -> None:
        for job in self.inflight.values():
            try:
                job.cancel(check=False)
            except Exception:  # best effort: the job may already be gone
                pass
        self.inflight.clear()
