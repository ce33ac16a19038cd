"""A driver killed (SIGKILL) at the moments no other test reaches: as its
ledger file appears, after the schema but before a migration, while the report
is written, and while a snapshot is taken. The rerun of the same command
always recovers, with nothing lost or duplicated."""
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
BASE = ["+experiment=smoke", "grid.topologies=[[4],[8]]", "seeds=2", "runner=tests.sweep_runners:fake"]


def _sweep(tmp_path, *extra, failpoint=None, report="false"):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("SWEEP_FAILPOINT", None)
    if failpoint:
        env["SWEEP_FAILPOINT"] = failpoint
    return subprocess.run([sys.executable, "-m", "sweep", *BASE, f"results_dir={tmp_path / 'sweep'}",
                           f"report={report}", *extra], cwd=tmp_path, env=env, capture_output=True,
                          text=True, timeout=600)


def _ok_runs(tmp_path) -> int:
    con = sqlite3.connect(tmp_path / "sweep" / "ledger.sqlite")
    try:
        return con.execute("SELECT COUNT(*) FROM runs WHERE status = 'ok'").fetchone()[0]
    finally:
        con.close()


@pytest.mark.parametrize("point", ["ledger-created", "schema-written"])
def test_driver_killed_while_creating_the_ledger_recovers(tmp_path, point):
    killed = _sweep(tmp_path, failpoint=point)
    assert killed.returncode == -signal.SIGKILL
    again = _sweep(tmp_path)
    assert again.returncode == 0, again.stderr[-2000:]
    assert _ok_runs(tmp_path) == 8


def test_driver_killed_before_migrating_an_old_ledger_recovers(tmp_path):
    assert _sweep(tmp_path).returncode == 0
    con = sqlite3.connect(tmp_path / "sweep" / "ledger.sqlite")
    con.execute("ALTER TABLE runs DROP COLUMN eval_return_best")  # a ledger from before the column
    con.commit()
    con.close()
    assert _sweep(tmp_path, "seeds=3", failpoint="schema-written").returncode == -signal.SIGKILL
    again = _sweep(tmp_path, "seeds=3")
    assert again.returncode == 0, again.stderr[-2000:]
    con = sqlite3.connect(tmp_path / "sweep" / "ledger.sqlite")
    cols = {r[1] for r in con.execute("PRAGMA table_info(runs)")}
    con.close()
    assert "eval_return_best" in cols and _ok_runs(tmp_path) == 12


def test_report_killed_mid_write_leaves_whole_files_and_the_rerun_completes(tmp_path):
    assert _sweep(tmp_path, report="true").returncode == 0
    first = (tmp_path / "sweep" / "report.html").read_bytes()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    # Kill report writers at a spread of moments; whichever moment it is, every
    # file left is either the old one or a new whole one.
    for delay in (0.5, 1.5, 3.0, 6.0):
        proc = subprocess.Popen([sys.executable, "-m", "analysis", str(tmp_path / "sweep")], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(delay)
        proc.kill()
        proc.wait()
        html = (tmp_path / "sweep" / "report.html").read_bytes()
        assert html == first, "a killed report changed report.html"
        for png in (tmp_path / "sweep" / "figures").glob("*.png"):
            assert png.read_bytes()[-8:] == b"\x00\x00\x00\x00IEND\xaeB`\x82"[-8:], png
    again = _sweep(tmp_path, report="true")   # a new invocation: the same report but its date
    assert again.returncode == 0 and (tmp_path / "sweep" / "report.html").read_text().rstrip().endswith("</html>")


def test_snapshot_killed_before_it_is_in_place_keeps_the_old_one(tmp_path):
    assert _sweep(tmp_path).returncode == 0
    dst = tmp_path / "published"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "sweep.snapshot", str(tmp_path / "sweep"), str(dst)]
    assert subprocess.run(cmd, env=env, capture_output=True).returncode == 0
    old = (dst / "ledger.sqlite").read_bytes()
    assert _sweep(tmp_path, "seeds=3").returncode == 0      # the live ledger moves on
    killed = subprocess.run(cmd, env={**env, "SWEEP_FAILPOINT": "snapshot-copied"}, capture_output=True)
    assert killed.returncode == -signal.SIGKILL
    assert (dst / "ledger.sqlite").read_bytes() == old       # untouched until a whole copy is ready
    assert subprocess.run(cmd, env=env, capture_output=True).returncode == 0
    con = sqlite3.connect(dst / "ledger.sqlite")
    assert con.execute("SELECT COUNT(*) FROM runs WHERE status = 'ok'").fetchone()[0] == 12
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "delete"
    con.close()


def test_snapshot_restore_refuses_a_folder_with_a_journal_beside_the_ledger(tmp_path):
    """SQLite would replay a leftover -wal into the restored file."""
    assert _sweep(tmp_path).returncode == 0
    dst = tmp_path / "live"
    dst.mkdir()
    (dst / "ledger.sqlite-wal").write_bytes(b"left by a crashed driver")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-m", "sweep.snapshot", str(tmp_path / "sweep"), str(dst)],
                         env=env, capture_output=True, text=True)
    assert out.returncode == 2 and "exists beside the destination" in out.stderr
    assert not (dst / "ledger.sqlite").exists()
