"""Keeping freed memory (runners/memory.py) changes where buffers lie, never
what is computed: the same short training, bit for bit, in two fresh processes."""
from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
GLIBC = platform.system() == "Linux" and platform.libc_ver()[0] == "glibc"
TRAIN = """
import json
import runners
from runners.spec import PPOConfig, RunSpec
spec = RunSpec(task="cartpole", net="ann", topology=[512], member_seeds=[0], threads=1,
               ppo=PPOConfig(envs=128, updates=2, eval=False, checkpoint_interval=0))
rec = runners.run_group(spec)[0]
print(json.dumps({k: v for k, v in rec["curve"].items() if k != "sps"}))  # sps is wall time
"""


def _run(keep: str) -> dict:
    env = {**os.environ, "SWEEP_KEEP_FREED_MEMORY": keep, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", TRAIN], cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=900, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_keep_freed_memory_takes_effect_on_glibc():
    code = "from runners import memory; print(memory.keep_freed_memory())"
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)},
                         capture_output=True, text=True, timeout=300, check=True)
    assert out.stdout.strip() == str(GLIBC)


@pytest.mark.slow
def test_training_is_bit_identical_with_memory_kept():
    default, kept = _run("0"), _run("1")
    assert len(default["policy_loss"]) == 2  # both runs trained their two updates
    assert json.dumps(default, sort_keys=True) == json.dumps(kept, sort_keys=True)



@pytest.mark.integration
@pytest.mark.skipif(not GLIBC, reason="mallopt and mallinfo2 are glibc's")
@pytest.mark.parametrize("keep", [True, False])
def test_sweep_workers_keep_freed_memory_as_configured(tmp_path, keep):
    """A real worker process: with executor.keep_freed_memory (the default) a
    64 MB block comes from the heap, without it glibc maps it apart."""
    import sqlite3

    from sweep.__main__ import main

    folder = tmp_path / "sweep"
    assert main(["+experiment=smoke", "grid.topologies=[[4]]", "seeds=1", "report=false", "executor.workers=1",
                 f"results_dir={folder}", "runner=tests.sweep_runners:heap_probe",
                 *([] if keep else ["executor.keep_freed_memory=false"])]) == 0
    con = sqlite3.connect(folder / "ledger.sqlite")
    try:
        mapped = [json.loads(m)["mmapped_bytes"] for (m,) in con.execute("SELECT metrics FROM runs")]
    finally:
        con.close()
    assert len(mapped) == 2  # ANN and SNN, one job each, in the same worker
    assert all(m == 0 for m in mapped) if keep else all(m >= 64 << 20 for m in mapped)
