"""What runs inside a worker: one job attempt, and the local pool's worker loop.

:func:`execute` is the single place where a job is run, whatever the executor
(local process, Ray task, Slurm job): it sets the thread count, builds the
``RunSpec``, calls the configured runner and returns its records.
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
from typing import Any, Callable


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
    trial: dict[str, Any] | None = None
    """A search trial's reference (sweep.search.trial_ref): the job reports its
    training returns to the trial and stops itself when the pruner says so."""


def execute(task: Attempt, on_update: Callable | None = None,
            on_start: Callable[[], None] | None = None) -> tuple[list[dict], str]:
    """Run one attempt here. Returns (records, worker description).

    ``on_start`` is called once the runner is imported and about to run: the
    moment from which ``executor.timeout_min`` counts (a cold worker's imports
    are not the job's time)."""
    from runners.spec import RunSpec

    from sweep.config import resolve_runner

    threads = int(task.spec.get("threads") or 0)
    if threads > 0:
        import torch

        torch.set_num_threads(threads)
    runner = resolve_runner(task.runner)
    spec = RunSpec.from_dict(task.spec)
    if task.trial is not None:
        from sweep.search import pruning_hook

        on_update = pruning_hook(task.trial, on_update)
    if on_start is not None:
        on_start()
    records = runner(spec, on_update=on_update)
    return records, describe_worker(task.spec.get("device", "cpu"))


def execute_captured(task: Attempt, on_update: Callable | None = None,
                     on_start: Callable[[], None] | None = None) -> tuple:
    """execute(), with the job's own exception turned into data: ("done",
    records, worker), ("pruned", why) for a search trial stopped by its pruner,
    or ("error", traceback). Every executor reports a job's outcome in this one
    format; only a dead worker is left to the executor."""
    try:
        records, worker = execute(task, on_update, on_start)
        return ("done", records, worker)
    except Exception as e:
        optuna = sys.modules.get("optuna")  # loaded if this job is a search trial
        if optuna is not None and isinstance(e, optuna.TrialPruned):
            return ("pruned", f"TrialPruned: {e}")
        return ("error", traceback.format_exc())


def describe_worker(device: str) -> str:
    return f"{socket.gethostname()}:{os.getpid()}:{device}"


# ---------------------------------------------------------------- local pool

def serve(conn, parent_pid: int, progress_seconds: float) -> None:
    """The local worker loop: receive an Attempt, send ("started",) when its
    runner starts, then ("done", records, worker) or ("error", traceback);
    ("progress", payload) while it trains. A None message ends the loop."""
    _die_with_parent(parent_pid)
    # Ctrl-C reaches the whole process group; the driver decides what stops.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    while True:
        try:
            task = conn.recv()
        except EOFError:
            return
        if task is None:
            return
        last = [0.0]

        def on_update(*args, **kwargs):
            # Rate-limited: a pipe write per PPO update would slow small runs.
            t = time.monotonic()
            if t - last[0] >= progress_seconds:
                last[0] = t
                conn.send(("progress", task.job_id, _picklable(args, kwargs)))

        kind, *rest = execute_captured(task, on_update, lambda: conn.send(("started", task.job_id)))
        try:
            payload = pickle.dumps((kind, task.job_id, *rest))
        except Exception as e:  # a runner's result the driver cannot receive is the job's error
            payload = pickle.dumps(("error", task.job_id, f"the runner's result cannot be sent to the driver "
                                    f"(it must pickle: plain numbers, strings, lists, dicts): "
                                    f"{type(e).__name__}: {e}"))
        conn.send_bytes(payload)


def _picklable(args, kwargs):
    payload = {"args": args, "kwargs": kwargs}
    try:
        pickle.dumps(payload)
        return payload
    except Exception:
        return {"repr": repr(payload)[:2000]}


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
