"""The one dispatch loop, for a grid and a search alike: take jobs from a
:class:`Feed` while the executor has room, record every attempt's outcome in
the ledger, retry failed attempts up to ``max_attempts``, and stop cleanly on
Ctrl-C or SIGTERM (what was in flight is recorded as ``interrupted`` and runs
again on resume)."""
from __future__ import annotations

import json
import logging
import signal
import sqlite3
import sys
import time
from collections import deque

from analysis.folder import SweepFolder
from runners import tasks
from runners.resume import latest as latest_checkpoint
from sweep import executors
from sweep.schema import SweepConfig, compile_cache
from sweep.executors import Event
from sweep.ledger import Ledger, check_results, last_line
from sweep.outcome import Outcome
from sweep.plan import Job
from sweep.progress import Progress
from sweep.trackers import FOLDER as TRACKING_DIR
from sweep.worker import Attempt

log = logging.getLogger("sweep")

INTERRUPTED = "interrupted"
"""What :func:`dispatch` returns after Ctrl-C or SIGTERM."""


class Interrupted(Exception):
    """Ctrl-C or SIGTERM: stop dispatching, record what was in flight, exit 130."""


class Feed:
    """Where the dispatch loop gets its jobs and tells their final outcomes:
    for a grid, the fixed list of jobs. The search (sweep/search.py) feeds a
    new Optuna trial whenever a worker is free and tells the study each outcome.

    Contract: ``next()`` returns None only when ``waiting()`` is False."""

    def __init__(self, jobs: list[Job]):
        self.queue = deque(jobs)
        self.size = len(jobs)
        """Jobs expected in all (sizes the executor)."""

    def waiting(self) -> bool:
        return bool(self.queue)

    def next(self) -> Job | None:
        return self.queue.popleft() if self.queue else None

    def retry(self, job: Job) -> None:
        self.queue.append(job)  # at the back: a transient cause gets time to pass

    def done(self, job: Job, records: list[dict]) -> None:
        """A successful attempt, already in the ledger."""

    def failed(self, job: Job, error: str) -> None:
        """The last allowed attempt failed, already in the ledger."""

    def pruned(self, job: Job, error: str) -> None:
        """The job stopped itself (a search trial's pruner), already in the ledger."""


def dispatch(cfg: SweepConfig, ledger: Ledger, feed: Feed, folder: SweepFolder, progress: Progress) -> str | None:
    """Run every job ``feed`` gives through the executor; returns None (the
    feed ran dry), :data:`INTERRUPTED`, or why the executor could not go on."""
    loop = _Loop(cfg, ledger, feed, folder, progress)
    previous = signal.signal(signal.SIGTERM, _raise_interrupted)
    previous_int = signal.getsignal(signal.SIGINT) or signal.default_int_handler
    ex = None
    try:
        ex = executors.make(cfg, folder, feed.size)
        log.info("executor %s", executors.placement(cfg, feed.size).describe(cfg.executor.name))
        while feed.waiting() or loop.inflight:
            while ex.free() > 0 and feed.waiting():
                loop.submit(ex, feed.next())
            for event in ex.poll():
                loop.record(event)
        return None
    except (KeyboardInterrupt, Interrupted):
        ignore_signals()  # a second Ctrl-C or SIGTERM must not cut the recording of the first short
        n = len(loop.inflight)
        log.warning("interrupted: %d job(s) in flight are left pending", n)
        print(f"sweep: interrupted; {n} job{'s' * (n != 1)} in flight {'are' if n != 1 else 'is'} left pending "
              "(finished runs are kept): rerun the same command to resume", file=sys.stderr, flush=True)
        return INTERRUPTED
    except RuntimeError as e:  # the executor cannot go on (e.g. workers die on start)
        log.error("%s", e)
        return str(e)
    finally:
        try:
            if ex is not None:
                ex.close()
            ledger.rollback()  # a write cut short by the signal must not be half-kept
            loop.abandon_inflight()
        finally:
            # The handler itself says whether an interruption happened: every path
            # that handles one ignores the signals first, including a signal that
            # lands in this finally after a normal return (a flag set in the except
            # clause would miss that one and re-arm SIGTERM while the driver exits).
            if signal.getsignal(signal.SIGTERM) is not signal.SIG_IGN:
                signal.signal(signal.SIGTERM, previous)
                signal.signal(signal.SIGINT, previous_int)


def ignore_signals() -> None:
    """Ignore SIGINT and SIGTERM from the first interruption on: the driver
    records the attempts in flight, stops its jobs and exits (130), and a
    second signal must not cut that short (the rerun resumes either way)."""
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, signal.SIG_IGN)


def _raise_interrupted(signum, frame):
    ignore_signals()  # once: the loop now winds down
    raise Interrupted(signal.Signals(signum).name)


class _Loop:
    """The state of one dispatch: the jobs in flight and the attempts each had."""

    def __init__(self, cfg: SweepConfig, ledger: Ledger, feed: Feed, folder: SweepFolder, progress: Progress):
        self.cfg, self.ledger, self.feed, self.folder, self.progress = cfg, ledger, feed, folder, progress
        self.limit = 60 * cfg.executor.timeout_min
        """Seconds an attempt may run (0 = no limit); every executor enforces it."""
        self.jobs: dict[str, Job] = {}
        self.tries: dict[str, int] = {}
        """Attempts per job in this invocation (``max_attempts`` counts these)."""
        self.errors: dict[str, str | None] = {}
        """job_id -> the exception line of its last attempt in this invocation, if it raised."""
        self.inflight: dict[str, tuple[int, float]] = {}
        """job_id -> (its attempt number, when it was submitted)."""

    def submit(self, ex, job: Job) -> None:
        """Start the next attempt of ``job`` on the executor and in the ledger."""
        self.jobs[job.job_id] = job
        self.tries.setdefault(job.job_id, 0)
        attempt = Attempt(job.job_id, self.ledger.attempts_so_far(job.job_id) + 1,
                          json.loads(json.dumps(job.spec)), self.cfg.runner,
                          hook=job.hook, hook_args=job.hook_args)
        if self.cfg.checkpoints:
            attempt.spec["checkpoint"] = str(self.folder.checkpoint(job.job_id))
        resumed_from = None
        if self.cfg.resume_every_min > 0 and tasks.get(job.spec["task"]).resumable:
            prefix = self.folder.resume_prefix(job.job_id)
            attempt.spec.update(resume=str(prefix), resume_every_min=self.cfg.resume_every_min,
                                resume_every_updates=self.cfg.resume_every_updates)
            resumed_from = latest_checkpoint(prefix)
        attempt.compile_cache = compile_cache(self.cfg)
        attempt.keep_freed_memory = self.cfg.executor.keep_freed_memory
        if self.cfg.trackers:
            attempt.trackers = list(self.cfg.trackers)
            attempt.tracking = {"folder": str(self.folder.root / TRACKING_DIR), "run_ids": [r.run_id for r in job.runs],
                                "start": resumed_from or 0}
        sent = ex.submit(attempt, self.limit)  # the attempt as sent, on the device and threads it was given
        worker = sent.worker
        started = time.time()
        self.ledger.start_attempt(job, attempt.attempt, sent.attempt.spec, worker, started, resumed_from)
        self.tries[job.job_id] += 1
        self.inflight[job.job_id] = (attempt.attempt, started)
        log.info("start %s attempt %d on %s", job.job_id, attempt.attempt, worker)
        self.progress.running(len(self.inflight))

    def record(self, ev: Event) -> None:
        """Record how an attempt ended; retry it or tell the feed its final outcome."""
        if ev.job_id not in self.inflight:
            return
        job = self.jobs[ev.job_id]
        attempt, started = self.inflight.pop(ev.job_id)
        now = time.time()
        if ev.outcome == Outcome.OK:
            try:
                check_results(job, ev.records)
            except ValueError as e:
                ev = Event(Outcome.ERROR, ev.job_id, worker=ev.worker, error=f"invalid result from {self.cfg.runner}: {e}")
        if ev.outcome == Outcome.OK:
            self._done(job, attempt, ev, started, now)
        elif ev.outcome == Outcome.PRUNED:
            self._pruned(job, attempt, ev, started, now)
        else:
            self._failed(job, attempt, ev, now)
        self.progress.running(len(self.inflight))

    def _done(self, job: Job, attempt: int, ev: Event, started: float, now: float) -> None:
        self.ledger.finish_job(job, attempt, ev.records, ev.worker, started, now)
        diverged = sum(r["status"] == "diverged" for r in ev.records)
        log.info("done %s in %.1fs%s", job.job_id, now - started, f" ({diverged} diverged)" if diverged else "")
        self.progress.finished(len(job.member_seeds), diverged=diverged)
        self.feed.done(job, ev.records)

    def _pruned(self, job: Job, attempt: int, ev: Event, started: float, now: float) -> None:
        """Stopped on purpose: final, never retried."""
        self.ledger.fail_attempt(job, attempt, Outcome.PRUNED, ev.error, ev.worker, now, final=True, status="pruned")
        log.info("pruned %s after %.1fs: %s", job.job_id, now - started, last_line(ev.error))
        self.progress.finished(len(job.member_seeds))
        self.feed.pruned(job, ev.error)

    def _failed(self, job: Job, attempt: int, ev: Event, now: float) -> None:
        """error, worker_died or timed_out: retried while max_attempts allows,
        except an error that repeats the previous attempt's exactly (same
        exception, same message): that one is deterministic (a bad option, a
        bug) and another attempt would only repeat it."""
        error = last_line(ev.error)
        repeated = ev.outcome == Outcome.ERROR and self.errors.get(job.job_id) == error
        self.errors[job.job_id] = error if ev.outcome == Outcome.ERROR else None
        final = self.tries[job.job_id] >= self.cfg.max_attempts or repeated
        self.ledger.fail_attempt(job, attempt, ev.outcome, ev.error, ev.worker, now, final)
        log.warning("%s %s attempt %d: %s%s", ev.outcome, job.job_id, attempt, error,
                    "; giving up (the same error as the attempt before: retrying would repeat it)" if repeated
                    else "; giving up" if final else "; will retry")
        log.info("traceback of %s attempt %d:\n%s", job.job_id, attempt, ev.error)
        if final:
            self.progress.failed(len(job.member_seeds))
            self.feed.failed(job, ev.error)
        else:
            self.feed.retry(job)

    def abandon_inflight(self) -> None:
        """The attempts still in flight when the loop stops: ``interrupted``, to run again on resume."""
        now = time.time()
        try:
            for job_id, (attempt, _) in self.inflight.items():
                self.ledger.fail_attempt(self.jobs[job_id], attempt, Outcome.INTERRUPTED,
                                         "the driver stopped before this attempt finished", "", now, final=False)
        except sqlite3.Error as e:  # e.g. the disk filled up: the next run's resume closes them instead
            log.warning("could not record the attempts in flight (%s); the next run closes them", e)
