"""Ctrl-C on a running sweep, as a terminal sends it: SIGINT to the driver's
whole process group, its workers included, while they start and while they
train. The console says what happened and how to go on, no worker prints a
traceback, the attempts in flight are recorded as interrupted (not as dead
workers), and the same command resumes."""
from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("when", ["starting", "training"])
def test_ctrl_c_says_rerun_to_resume_and_records_interrupted(tmp_path, when):
    folder = tmp_path / "sweep"
    args = [sys.executable, "-m", "sweep", "+experiment=smoke", "grid.topologies=[[4]]", "seeds=2", "report=false",
            "executor.workers=2", "runner=tests.sweep_runners:fake", "+task.options.sleep=60", "progress=false",
            f"results_dir={folder}"]
    # A suite started in the background (`nohup ... &`) inherits SIGINT ignored, and so would the driver,
    # which a terminal's Ctrl-C then could not reach: give it the disposition a terminal's process has.
    driver = subprocess.Popen(args, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, start_new_session=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    ledger = folder / "ledger.sqlite"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and driver.poll() is None:
        time.sleep(0.2 if when == "training" else 0.02)
        if when == "starting" and (folder / "sweep.log").exists() and "executor" in (folder / "sweep.log").read_text():
            time.sleep(0.3)  # the workers are being spawned: their interpreters start and import
            break
        if when == "training" and ledger.exists() and "start" in (folder / "sweep.log").read_text():
            time.sleep(3.0)  # their runners are sleeping
            break
    assert driver.poll() is None
    os.killpg(driver.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
    out, err = driver.communicate(timeout=120)
    assert driver.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert "rerun the same command to resume" in err
    con = sqlite3.connect(ledger)
    try:
        outcomes = {o for (o,) in con.execute("SELECT outcome FROM attempts")}
        open_ = con.execute("SELECT COUNT(*) FROM attempts WHERE finished_at IS NULL").fetchone()[0]
    finally:
        con.close()
    assert outcomes <= {"interrupted"} and open_ == 0
    if when == "training":
        assert outcomes == {"interrupted"}
