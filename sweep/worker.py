"""What runs inside a worker: one job attempt, and the local pool's worker loop.

:func:`execute` is the single place where a job is run, whatever the executor
(local process, Ray task, Slurm job): it sets the thread count, builds the
``RunSpec``, wraps ``on_update`` in the job's hook if it has one, calls the
configured runner and returns its records. Runner and hook are named by
"module:function", so this module knows no particular client of them (the
search's pruner among them): a hook that wants the job to end on purpose
raises :class:`Stop`.
"""
from __future__ import annotations

import ctypes
import os
import pickle
import signal
import socket
import sys
import threading
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from sweep.callables import resolve_runner
from sweep.outcome import Outcome
from sweep.trackers import TRACKERS, RunInfo, steps_per_update, wrap


@dataclass
class Attempt:
    """One attempt of one job, as sent to a worker (plain data, picklable)."""

    job_id: str
    attempt: int
    """1-based, counted over every invocation of the sweep."""
    spec: dict[str, Any]
    """The RunSpec as a plain dict; the executor sets its device and threads."""
    runner: str
    """"module:function" of the job callable (SweepConfig.runner)."""
    hook: str = ""
    """"module:function" wrapping the runner's ``on_update`` (:attr:`sweep.plan.Job.hook`); "" for none."""
    hook_args: dict[str, Any] | None = None
    """Plain data the hook is built from (:attr:`sweep.plan.Job.hook_args`)."""
    compile_cache: str = ""
    """TORCHINDUCTOR_CACHE_DIR for the job (:func:`sweep.schema.compile_cache`); "" leaves torch's default."""
    trackers: list[str] | None = None
    """The ``trackers`` setting: factories of live-curve trackers (sweep/trackers.py)."""
    tracking: dict[str, Any] | None = None
    """What the trackers are built with: folder, run_ids (member order), start (the update resumed from)."""
    keep_freed_memory: bool = False
    """The ``executor.keep_freed_memory`` setting: glibc keeps freed memory in this process from the job on."""


class Stop(Exception):
    """Raised by a job's hook to end the job on purpose: reported as
    ``pruned`` (final, never retried), with ``"{type name}: {message}"`` as
    its reason, never as an error."""


def execute(task: Attempt, on_update: Callable | None = None,
            on_start: Callable[[], None] | None = None) -> tuple[list[dict], str]:
    """Run one attempt here. Returns (records, worker description).

    ``on_start`` is called once the runner is imported and about to run: the
    moment from which ``executor.timeout_min`` counts (a cold worker's imports
    are not the job's time)."""
    from runners import memory, numerics
    from runners.spec import RunSpec

    if task.keep_freed_memory:  # for this job's allocations and every later one of the process
        memory.keep_freed_memory()

    if task.compile_cache:  # read by inductor at its first compile, so before the runner
        os.environ["TORCHINDUCTOR_CACHE_DIR"] = task.compile_cache
    threads = int(task.spec.get("threads") or 0)
    if threads > 0:
        import torch

        torch.set_num_threads(threads)
    runner = resolve_runner(task.runner)
    spec = RunSpec.from_dict(task.spec)
    if task.hook:
        on_update = resolve_runner(task.hook, what="hook")(task.hook_args, on_update)
    trackers = _trackers(task)
    on_update = wrap(on_update, trackers)
    if on_start is not None:
        on_start()
    try:
        records = runner(spec, on_update=on_update)
    finally:
        for t in trackers:
            t.close()
    machine = numerics.describe(spec.device)
    for r in records if isinstance(records, list) else []:
        if isinstance(r, dict):
            r["machine"] = machine
    return records, describe_worker(task.spec.get("device", "cpu"))


def _trackers(task: Attempt) -> list:
    """The attempt's trackers, built (sweep/trackers.py); none without ``tracking``."""
    if not task.trackers or not task.tracking:
        return []
    t = task.tracking
    runs = [RunInfo(r, steps_per_update(task.spec)) for r in t["run_ids"]]
    return [resolve_runner(TRACKERS.get(name, name), what=f"trackers: {name}", call="fn(folder, runs, start)")(
        Path(t["folder"]), runs, int(t.get("start") or 0)) for name in task.trackers]


def execute_captured(task: Attempt, on_start: Callable[[], None] | None = None) -> tuple:
    """execute(), with the job's own end turned into data: (OK, records,
    worker), (PRUNED, why) when a hook stopped it (:class:`Stop`), or (ERROR,
    traceback). Every executor reports a job's outcome in this one format;
    only a dead worker or a time limit is left to the executor."""
    try:
        records, worker = execute(task, on_start=on_start)
        return (Outcome.OK, records, worker)
    except Stop as e:
        return (Outcome.PRUNED, f"{type(e).__name__}: {e}")
    except Exception:
        return (Outcome.ERROR, traceback.format_exc())


def describe_worker(device: str) -> str:
    return f"{socket.gethostname()}:{os.getpid()}:{device}"


# ---------------------------------------------------------------- local pool

def serve(conn, parent_pid: int) -> None:
    """The local worker loop: receive an Attempt, send ("started", job_id)
    when its runner starts, then (outcome, job_id, ...) as
    :func:`execute_captured` returns it. A None message ends the loop."""
    _die_with_parent(parent_pid)
    # Ctrl-C reaches the whole process group; the driver decides what stops.
    # (The local pool starts workers with it ignored and blocked already.)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    while True:
        try:
            task = conn.recv()
        except EOFError:
            return
        if task is None:
            return
        kind, *rest = execute_captured(task, lambda: conn.send(("started", task.job_id)))
        try:
            payload = pickle.dumps((kind, task.job_id, *rest))
        except Exception as e:  # a runner's result the driver cannot receive is the job's error
            payload = pickle.dumps((Outcome.ERROR, task.job_id, f"the runner's result cannot be sent to the driver "
                                    f"(it must pickle: plain numbers, strings, lists, dicts): "
                                    f"{type(e).__name__}: {e}"))
        conn.send_bytes(payload)


def _die_with_parent(parent_pid: int) -> None:
    """A SIGKILLed driver must not leave workers training for nobody."""
    if sys.platform.startswith("linux"):
        try:
            PR_SET_PDEATHSIG = 1
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
        except OSError:
            pass
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)

    def watch():  # fallback where prctl does not exist
        while True:
            time.sleep(2.0)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, daemon=True).start()
