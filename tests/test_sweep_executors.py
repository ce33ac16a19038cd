"""The cluster backends on the same ledger and retry rules: submitit (its local
executor runs the Slurm code path as subprocesses here) and a local Ray
instance. One job raises: recorded with its traceback, retried, failed; the
others complete; exit code 1."""
from __future__ import annotations

import importlib.util
import sqlite3

import pytest

from sweep.__main__ import main

HAS_RAY = importlib.util.find_spec("ray") is not None


def _sweep(tmp_path, executor: list[str]) -> sqlite3.Connection:
    folder = tmp_path / "sweep"
    code = main(["+experiment=smoke", "grid.topologies=[[4],[8]]", "seeds=1", "report=false",
                 "runner=tests.sweep_runners:raising", "+task.options.fail_net=snn",
                 "+task.options.fail_width=8", "max_attempts=2", f"results_dir={folder}", *executor])
    assert code == 1
    return sqlite3.connect(folder / "ledger.sqlite")


def _check(con: sqlite3.Connection) -> None:
    runs = dict(con.execute("SELECT run_id, status FROM runs"))
    assert len(runs) == 4
    assert {k for k, v in runs.items() if v == "failed"} == {"cartpole.snn.8.s0"}
    assert sum(v == "ok" for v in runs.values()) == 3
    status, attempts, error = con.execute(
        "SELECT status, attempts, error FROM jobs WHERE job_id = 'cartpole.snn.8.s0'").fetchone()
    assert (status, attempts) == ("failed", 2) and "deliberate failure" in error and "Traceback" in error
    assert con.execute("SELECT outcome FROM attempts WHERE job_id = 'cartpole.snn.8.s0'").fetchall() == [("error",)] * 2


def test_submitit_local_executor(tmp_path):
    con = _sweep(tmp_path, ["executor=slurm", "executor.cluster=local", "executor.workers=2",
                            "executor.timeout_min=5"])
    _check(con)
    assert (tmp_path / "sweep" / "submitit").is_dir()


@pytest.mark.skipif(not HAS_RAY, reason="ray is not installed (pip install ray); it is optional")
def test_ray_local_instance(tmp_path):
    con = _sweep(tmp_path, ["executor=ray", "executor.workers=2"])
    _check(con)
