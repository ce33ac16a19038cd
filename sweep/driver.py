"""The sweep driver: the one process that owns the ledger.

compose -> expand -> (dry run: print and stop) -> lock the folder -> record
provenance -> dispatch jobs to an executor -> record every outcome, retrying
failed attempts up to ``max_attempts`` -> summary -> report.

Exit codes: 0 every run of the grid has a result (ok or diverged); 1 some runs
failed after their attempts (or the report failed, or the sweep stopped
early); 2 a bad config or a folder in use (raised as ConfigError, see
sweep/__main__.py); 130 interrupted (Ctrl-C / SIGTERM).
"""
from __future__ import annotations

import dataclasses
import errno
import json
import logging
import os
import platform
import signal
import socket
import sqlite3
import sys
import time
from collections import deque
from pathlib import Path

from sweep import executors, provenance
from sweep.config import ConfigError, SweepConfig, cores, resolve_runner
from sweep.expand import Job, expand, grid_runs, seeds_per_job, settings, settings_diff, variants
from sweep.ledger import FILENAME, Ledger, NotALedger, check_results, existing, last_line
from sweep.lock import SweepLock
from sweep.worker import Attempt

log = logging.getLogger("sweep")

LOG_FILE = "sweep.log"


class Interrupted(Exception):
    """Ctrl-C or SIGTERM: stop dispatching, record what was in flight, exit 130."""


def run(cfg: SweepConfig, argv: list[str]) -> int:
    """Run (or resume, or dry-run) the sweep described by cfg; returns the exit code."""
    if cfg.search.enabled:  # an Optuna study instead of the grid, same machinery
        from sweep import search

        return search.run(cfg, argv)
    sweep_dir = Path(cfg.results_dir)
    ledger_path = sweep_dir / FILENAME
    runs = grid_runs(cfg)
    finished = _check_resumable(ledger_path, cfg)
    if cfg.dry_run:
        _print_plan(cfg, runs, expand(cfg, finished), finished, ledger_path)
        return 0

    resolve_runner(cfg.runner)  # imports it: code execution, only now that jobs will run
    make_sweep_dir(sweep_dir)
    with SweepLock(sweep_dir):
        handler = _log_to(sweep_dir / LOG_FILE)
        try:
            return _run_locked(cfg, argv, sweep_dir, runs)
        except (sqlite3.OperationalError, OSError) as e:
            if not disk_full(e):
                raise
            log.error("disk full: %s", e)
            print(f"sweep: the disk holding {sweep_dir} is full ({e}); free some space and rerun the same "
                  "command: it resumes, and every run finished so far is kept", file=sys.stderr)
            return 1
        finally:
            log.removeHandler(handler)
            handler.close()


def disk_full(e: BaseException) -> bool:
    """Whether an error means that the disk (or the ledger's size limit) is full."""
    return (isinstance(e, OSError) and e.errno == errno.ENOSPC) or "disk is full" in str(e)


def make_sweep_dir(sweep_dir: Path) -> None:
    """Create the sweep folder, or say in one line why it cannot be one."""
    try:
        sweep_dir.mkdir(parents=True, exist_ok=True)
        if not os.access(sweep_dir, os.W_OK | os.X_OK):
            raise PermissionError(13, "not writable")
    except OSError as e:
        raise ConfigError(f"results_dir: {sweep_dir} cannot be the sweep folder ({e.strerror or e}); "
                          "allowed: a writable folder, or a path where one can be created") from e


def _check_resumable(ledger_path: Path, cfg: SweepConfig) -> set[str]:
    """Finished run ids of an existing sweep in this folder, after checking that
    it was made with the same settings (a different grid is fine)."""
    for parent in (ledger_path.parent, *ledger_path.parent.parents):
        if parent.exists():
            if not parent.is_dir():
                raise ConfigError(f"results_dir: {parent} is a file, so {ledger_path.parent} cannot be the "
                                  "sweep folder; allowed: a folder, or a path where one can be created")
            break
    try:
        if not existing(ledger_path):
            return set()
    except NotALedger as e:
        raise ConfigError(f"results_dir: {e}; move it away or choose another results_dir") from e
    ledger = Ledger(ledger_path, readonly=True)
    try:
        old = ledger.meta("settings")
        finished = ledger.finished_run_ids()
    finally:
        ledger.close()
    diff = settings_diff(old, settings(cfg)) if old is not None else None
    if diff:
        raise ConfigError(f"results_dir: {ledger_path.parent} holds a sweep made with other settings "
                          f"({diff}); resume it with the same settings, or choose another results_dir")
    return finished


def _run_locked(cfg: SweepConfig, argv: list[str], sweep_dir: Path, runs) -> int:
    t0 = time.time()
    ledger = Ledger(sweep_dir / FILENAME, journal=cfg.ledger_journal)
    interrupted = ledger.close_interrupted(t0)
    if interrupted:
        log.info("resume: %d attempt(s) were in flight when the last driver stopped", interrupted)
    _write_meta(ledger, cfg, argv, t0)
    jobs = expand(cfg, ledger.finished_run_ids())
    ledger.sync(runs, jobs)
    run_ids = [r.run_id for r in runs]
    before = ledger.counts(run_ids)
    log.info("sweep %s: %d runs, %d finished before, %d to run in %d jobs (%d seeds per job)",
             cfg.name, len(runs), before["ok"] + before["diverged"],
             sum(len(j.seeds) for j in jobs), len(jobs), seeds_per_job(cfg))
    if cfg.checkpoints:
        (sweep_dir / "checkpoints").mkdir(exist_ok=True)

    progress = Progress(len(runs), before, enabled=cfg.progress)
    stopped = None
    if jobs:
        stopped = _dispatch(cfg, ledger, jobs, sweep_dir, progress)
    progress.close()

    after = ledger.counts(run_ids)
    failed = ledger.failed_runs(run_ids)
    ledger.close()
    done = after["ok"] + after["diverged"]
    summary = (f"sweep {cfg.name}: {done}/{len(runs)} runs done (ok {after['ok']}, diverged "
               f"{after['diverged']}), failed {after['failed']}, in {_duration(time.time() - t0)}; "
               f"ledger {sweep_dir / FILENAME}")
    log.info(summary)
    print(summary, file=sys.stderr)
    for run_id, reason in failed[:FAILED_SHOWN]:
        print(f"  failed {run_id}: {reason or '(no reason recorded)'}", file=sys.stderr)
    if len(failed) > FAILED_SHOWN:
        print(f"  ... and {len(failed) - FAILED_SHOWN} more failed runs (sweep.log has every traceback)",
              file=sys.stderr)
    return finish(cfg, sweep_dir, stopped, complete=done == len(runs), reportable=done > 0, what="sweep")


STARTUP_GRACE = 600.0
"""Seconds a local attempt may take to start its runner (worker spawn, imports)
before its time limit starts counting anyway."""

FAILED_SHOWN = 10
"""Failed runs the closing lines name, each with the first line of its reason."""


def finish(cfg: SweepConfig, sweep_dir: Path, stopped: str | None, complete: bool, reportable: bool,
           what: str) -> int:
    """Exit code of a sweep or a search, writing the report when there is
    something to report: 130 interrupted (no report), 1 stopped early or not
    complete, else 0; a failed report makes it non-zero too."""
    if stopped == "interrupted":
        return 130
    code = 0 if complete else 1
    if stopped:
        print(f"{what} stopped early: {stopped}", file=sys.stderr)
        code = 1
    if cfg.report and reportable:
        code = max(code, _report(sweep_dir))
    return code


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


def _dispatch(cfg: SweepConfig, ledger: Ledger, jobs: list[Job], sweep_dir: Path,
              progress: "Progress", feed: Feed | None = None) -> str | None:
    """Run every job through the executor; returns None, 'interrupted', or why
    it stopped. ``feed``: where jobs come from, default ``Feed(jobs)``."""
    feed = feed if feed is not None else Feed(jobs)
    by_id: dict[str, Job] = {}
    tries: dict[str, int] = {}  # attempts in this invocation
    inflight: dict[str, tuple[int, float]] = {}  # job_id -> (attempt, started)
    # The time limit counts from the runner's start where the executor reports
    # it (local workers send "started"), else from submission.
    clock: dict[str, float] = {}
    previous = _on_signal(signal.SIGTERM)
    # The driver enforces the time limit where it sees attempts start; Slurm
    # enforces its own (a queued job has not started when it is submitted).
    limit = 60 * cfg.executor.timeout_min if cfg.executor.name != "slurm" else 0.0
    ex = None
    try:
        ex = executors.make(cfg, sweep_dir, feed.size)
        log.info("executor %s", executors.placement(cfg, feed.size).describe(cfg.executor.name))
        while feed.waiting() or inflight:
            while ex.free() > 0 and feed.waiting():
                job = feed.next()
                by_id[job.job_id] = job
                tries.setdefault(job.job_id, 0)
                attempt = Attempt(job.job_id, ledger.attempts_so_far(job.job_id) + 1,
                                  json.loads(json.dumps(job.spec)), cfg.runner,
                                  trial=getattr(job, "trial", None))
                if cfg.checkpoints:
                    attempt.spec["checkpoint"] = str(sweep_dir / "checkpoints" / f"{job.job_id}.pt")
                worker = ex.submit(attempt)  # fills in the attempt's device and threads
                started = time.time()
                ledger.start_attempt(job, attempt.attempt, attempt.spec, worker, started)
                tries[job.job_id] += 1
                inflight[job.job_id] = (attempt.attempt, started)
                # Until the runner reports its start, the clock allows a generous start-up
                # on top of the limit (spawn, imports), so a worker hung before its job
                # starts is stopped too.
                clock[job.job_id] = started if not ex.reports_start else started + max(limit, STARTUP_GRACE)
                log.info("start %s attempt %d on %s", job.job_id, attempt.attempt, worker)
                progress.running(len(inflight))
            events = ex.poll()
            for ev in events:
                if ev.kind == "started" and ev.job_id in inflight:
                    clock[ev.job_id] = time.time()
            if limit:
                events += _overdue(ex, clock, limit, {e.job_id for e in events if e.kind not in ("progress", "started")})
            for ev in events:
                if ev.kind in ("progress", "started") or ev.job_id not in inflight:
                    continue
                job = by_id[ev.job_id]
                attempt_no, started = inflight.pop(ev.job_id)
                clock.pop(ev.job_id, None)
                now = time.time()
                if ev.kind == "done":
                    try:
                        check_results(job, ev.records)
                    except ValueError as e:
                        ev = executors.Event("error", ev.job_id, worker=ev.worker,
                                             error=f"invalid result from {cfg.runner}: {e}")
                if ev.kind == "done":
                    ledger.finish_job(job, attempt_no, ev.records, ev.worker, started, now)
                    diverged = sum(r["status"] == "diverged" for r in ev.records)
                    log.info("done %s in %.1fs%s", job.job_id, now - started,
                             f" ({diverged} diverged)" if diverged else "")
                    progress.finished(len(job.seeds), diverged=diverged)
                    feed.done(job, ev.records)
                elif ev.kind == "pruned":  # stopped on purpose: final, never retried
                    ledger.fail_attempt(job, attempt_no, "pruned", ev.error, ev.worker, now,
                                        final=True, status="pruned")
                    log.info("pruned %s after %.1fs: %s", job.job_id, now - started,
                             last_line(ev.error))
                    progress.finished(len(job.seeds))
                    feed.pruned(job, ev.error)
                else:
                    final = tries[job.job_id] >= cfg.max_attempts
                    outcome = ev.kind if ev.kind in ("error", "timed_out") else "worker_died"
                    ledger.fail_attempt(job, attempt_no, outcome, ev.error, ev.worker, now, final)
                    log.warning("%s %s attempt %d: %s%s", outcome, job.job_id, attempt_no,
                                last_line(ev.error), "; giving up" if final else "; will retry")
                    log.info("traceback of %s attempt %d:\n%s", job.job_id, attempt_no, ev.error)
                    if final:
                        progress.failed(len(job.seeds))
                        feed.failed(job, ev.error)
                    else:
                        feed.retry(job)
                progress.running(len(inflight))
        return None
    except (KeyboardInterrupt, Interrupted):
        log.warning("interrupted: %d job(s) in flight are left pending", len(inflight))
        return "interrupted"
    except RuntimeError as e:  # the executor cannot go on (e.g. workers die on start)
        log.error("%s", e)
        return str(e)
    finally:
        signal.signal(signal.SIGTERM, previous)
        if ex is not None:
            ex.close()
        ledger.con.rollback()  # a write cut short by the signal must not be half-kept
        now = time.time()
        try:
            for job_id, (attempt_no, _) in inflight.items():
                ledger.fail_attempt(by_id[job_id], attempt_no, "worker_died",
                                    "the driver stopped before this attempt finished", "", now, final=False)
        except sqlite3.Error as e:  # e.g. the disk filled up: the next run's resume closes them instead
            log.warning("could not record the attempts in flight (%s); the next run closes them", e)


def _overdue(ex, clock: dict[str, float], limit: float, answered: set[str]) -> list:
    """Cancel the attempts running longer than ``limit`` seconds since their
    clock started (other than those with an answer in this poll); a
    ``timed_out`` event for each."""
    now, events = time.time(), []
    for job_id, started in clock.items():
        if job_id not in answered and now - started > limit:
            worker = ex.cancel(job_id)
            events.append(executors.Event(
                "timed_out", job_id, worker=worker,
                error=f"stopped after {now - started:.0f} s: past executor.timeout_min={limit / 60:g}"))
    return events


def _on_signal(sig):
    def handler(signum, frame):
        raise Interrupted(signal.Signals(signum).name)

    return signal.signal(sig, handler)


def _report(sweep_dir: Path) -> int:
    try:
        from analysis.report import write_report

        path = write_report(sweep_dir)
    except Exception as e:  # the runs are safe in the ledger; say why and exit 1
        log.exception("report failed")
        print(f"report failed: {type(e).__name__}: {e} (the runs are in the ledger; rerun the same "
              "command to retry the report)", file=sys.stderr)
        return 1
    log.info("report %s", path)
    print(f"report: {path}", file=sys.stderr)
    return 0


# ---------------------------------------------------------------- provenance

def _write_meta(ledger: Ledger, cfg: SweepConfig, argv: list[str], now: float) -> None:
    sha, dirty = provenance.commit()
    values = {
        "name": cfg.name,
        "config": dataclasses.asdict(cfg),
        "command": [sys.executable, "-m", "sweep", *argv],
        "git_commit": sha,
        "git_dirty": dirty,
        "versions": provenance.versions(),
        "machine": {"hostname": socket.gethostname(), "platform": platform.platform(),
                    "cpu_count": cores(), "python": platform.python_version()},
        "device": _device(cfg.device),
        "settings": settings(cfg),
        "invocations": int(ledger.meta("invocations", 0)) + 1,
        "updated_at": now,
    }
    if ledger.meta("created_at") is None:
        values["created_at"] = now
    ledger.set_meta(values)


def _device(device: str) -> str:
    if not device.startswith("cuda"):
        return "cpu"
    import torch

    names = [f"cuda:{i} {torch.cuda.get_device_name(i)}" for i in range(torch.cuda.device_count())]
    return ", ".join(names)


# ---------------------------------------------------------------- output

def _log_to(path: Path) -> logging.Handler:
    handler = logging.FileHandler(path)
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    log.propagate = False  # the terminal shows the bar and the summary, not every line
    return handler


class Progress:
    """done / total, failed, diverged and ETA: a tqdm bar on a terminal, a plain
    line per 10% elsewhere (CI logs, files)."""

    def __init__(self, total: int, before: dict[str, int], enabled: bool = True):
        from tqdm import tqdm

        self.total = total
        self.done = before["ok"] + before["diverged"]
        self.n_failed, self.n_diverged, self.n_running = 0, before["diverged"], 0
        self.t0 = time.monotonic()
        self.start_done = self.done
        # tqdm draws nothing on a terminal without a size (e.g. some ptys): plain lines there
        self.tty = enabled and sys.stderr.isatty() and _terminal_columns() > 0
        self.plain = enabled and not self.tty
        self.next_line = 0.1
        self.bar = tqdm(total=total, initial=self.done, unit="run", dynamic_ncols=True,
                        smoothing=0.05) if self.tty else None
        self._show()

    def running(self, n: int) -> None:
        self.n_running = n
        self._show()

    def finished(self, n: int, diverged: int = 0) -> None:
        self.done += n
        self.n_diverged += diverged
        if self.bar is not None:
            self.bar.update(n)
        self._show()

    def failed(self, n: int) -> None:
        self.n_failed += n
        self._show()

    def _show(self) -> None:
        if self.bar is not None:
            self.bar.set_postfix(failed=self.n_failed, diverged=self.n_diverged,
                                 running=self.n_running, refresh=False)
            self.bar.refresh()
        elif self.plain and self.total and (self.done + self.n_failed) / self.total >= self.next_line:
            while (self.done + self.n_failed) / self.total >= self.next_line:
                self.next_line += 0.1
            print(f"[sweep] {self.done}/{self.total} done, {self.n_failed} failed, "
                  f"{self.n_diverged} diverged, ETA {self._eta()}", file=sys.stderr, flush=True)

    def _eta(self) -> str:
        rate = (self.done - self.start_done) / max(1e-9, time.monotonic() - self.t0)
        left = self.total - self.done - self.n_failed
        return _duration(left / rate) if rate > 0 else "?"

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _terminal_columns() -> int:
    try:
        return os.get_terminal_size(sys.stderr.fileno()).columns
    except OSError:
        return 0


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}h{m:02d}m" if h else (f"{m}m{s:02d}s" if m else f"{s}s")


def _print_plan(cfg: SweepConfig, runs, jobs: list[Job], finished: set[str], ledger_path: Path) -> None:
    k = seeds_per_job(cfg)
    total_jobs = len(expand(cfg))
    n_done = sum(r.run_id in finished for r in runs)
    place = executors.placement(cfg, max(1, len(jobs)))
    print(f"sweep {cfg.name}: task {cfg.task.name}, nets {', '.join(cfg.grid.nets)}, "
          f"{len(cfg.grid.topologies)} topologies, seeds 0..{cfg.seeds - 1}")
    if cfg.axes:
        n = len(variants(cfg))
        print("axes: " + "; ".join(f"{k} in [{', '.join(map(str, v))}]" for k, v in sorted(cfg.axes.items()))
              + f" -> {n} variants x {len(runs) // n} runs")
    print(f"jobs: {len(runs)}")
    print(f"grouping: {k} seed{'s' * (k != 1)} per job (seeds_per_job={cfg.seeds_per_job or 'auto'}, "
          f"device {cfg.device}) -> {total_jobs} jobs of (task, net, topology)")
    if ledger_path.exists():
        print(f"ledger {ledger_path}: {n_done} runs already finished; to run: "
              f"{sum(len(j.seeds) for j in jobs)} runs in {len(jobs)} jobs")
    else:
        print(f"ledger {ledger_path}: new")
    print(f"executor {place.describe(cfg.executor.name)}; max_attempts {cfg.max_attempts}")
    if jobs:
        print(f"first jobs (dispatch order: {cfg.grid.order}):")
        for job in jobs[:5]:
            print(f"  {job.job_id}  seeds {job.seeds}")
        if len(jobs) > 5:
            print(f"  ... and {len(jobs) - 5} more")
