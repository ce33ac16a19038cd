"""Scheduler overhead: the paper's 1200-run Cartpole grid with a no-op runner
on 2 local workers, one seed per job. Everything the sweep does per job is
measured (pipe round trip, result checks, two ledger commits, the log line),
nothing of training. Expected: well under 50 ms per job.

    python bench/bench_scheduler.py [--jobs-from cartpole_grid] [--workers 2]

Prints ms per job over the dispatch (first start to last finish in the
ledger) and over the whole command (with composing, worker start and close).
"""
from __future__ import annotations

import argparse
import sqlite3
import sys
import tempfile
import time
from pathlib import Path

if __package__ in (None, ""):  # run as a script: make the repo importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

RESULT = {"status": "ok", "reason": None, "eval_return": 0.0, "eval_return_best": None, "eval_loss": None, "train_seconds": 0.0,
          "eval_seconds": 0.0, "n_params": 0, "metrics": {}, "curve": {}}


def noop(spec, on_update=None):
    """A runner that trains nothing: one well-formed record per seed."""
    return [{"seed": s, "device": spec.device, **RESULT} for s in spec.member_seeds]


def main() -> int:
    from bench.common import machine_line
    from sweep.__main__ import main as sweep_main

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--experiment", default="cartpole_grid")
    p.add_argument("--workers", type=int, default=2)
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "sweep"
        t0 = time.perf_counter()
        code = sweep_main([f"+experiment={args.experiment}", "runner=bench.bench_scheduler:noop",
                           f"executor.workers={args.workers}", "seeds_per_job=1", "report=false",
                           "progress=false", f"results_dir={folder}"])
        wall = time.perf_counter() - t0
        con = sqlite3.connect(folder / "ledger.sqlite")
        (jobs,) = con.execute("SELECT COUNT(*) FROM jobs WHERE status = 'done'").fetchone()
        first, last = con.execute("SELECT MIN(started_at), MAX(finished_at) FROM attempts").fetchone()
        con.close()
    print(machine_line(threads=1))
    print(f"scheduler: {jobs} jobs, {args.workers} workers, no-op runner, exit code {code}")
    print(f"dispatch: {1000 * (last - first) / jobs:.2f} ms per job ({last - first:.2f} s, first start to last finish)")
    print(f"whole command: {1000 * wall / jobs:.2f} ms per job ({wall:.2f} s, with composing and worker start)")
    return code


if __name__ == "__main__":
    sys.exit(main())
