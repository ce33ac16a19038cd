"""Nothing in a results folder runs code: a planted checkpoint (a pickle whose
loading would create a file) is refused with one line by every path that
reads checkpoints: ``python -m runners evaluate``, its video, and the report
that renders a sweep's best policies. A symlink planted where a checkpoint
is written is replaced, its target untouched."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import torch

from runners import RunSpec, run_group

ROOT = Path(__file__).resolve().parents[1]


class Payload:
    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def _plant(path: Path, marker: Path) -> None:
    torch.save({"spec": {"task": "cartpole"}, "model": Payload(marker)}, path)


def _runners(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "runners", *args], env=env, capture_output=True, text=True,
                          timeout=900)


def test_evaluate_and_video_refuse_a_planted_checkpoint(tmp_path):
    marker = tmp_path / "pwned"
    planted = tmp_path / "policy.pt"
    _plant(planted, marker)
    for extra in ([], [f"video={tmp_path / 'clip.gif'}"]):
        out = _runners("evaluate", f"checkpoint={planted}", *extra)
        assert out.returncode == 2
        assert "refused" in out.stderr and len(out.stderr.strip().splitlines()) == 1, out.stderr
        assert not marker.exists()


def test_the_report_never_runs_a_checkpoint_planted_in_a_sweep_folder(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    sweep = tmp_path / "sweep"
    done = subprocess.run([sys.executable, "-m", "sweep", "+experiment=smoke", "seeds=1", "grid.nets=[ann]",
                           "grid.topologies=[[8]]", "checkpoints=true", "report=false", f"results_dir={sweep}"],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    marker = tmp_path / "pwned"
    (checkpoint,) = (sweep / "checkpoints").glob("*.pt")
    _plant(checkpoint, marker)
    report = subprocess.run([sys.executable, "-m", "analysis", str(sweep)], cwd=tmp_path, env=env,
                            capture_output=True, text=True, timeout=900)
    assert report.returncode == 0, report.stderr[-2000:]
    assert not marker.exists()
    assert "refused" in (sweep / "report.md").read_text()  # the clip's place says why it is missing


def test_a_checkpoint_written_over_a_symlink_replaces_the_link_not_its_target(tmp_path):
    target = tmp_path / "precious.txt"
    target.write_text("keep me")
    link = tmp_path / "policy.pt"
    link.symlink_to(target)
    spec = {"task": "cartpole", "net": "ann", "topology": [8], "member_seeds": [0], "checkpoint": str(link),
            "ppo": {"envs": 8, "rollouts": 8, "updates": 2, "eval_envs": 2, "checkpoint_interval": 0}}
    run_group(RunSpec.from_dict(spec))
    assert target.read_text() == "keep me"
    assert not link.is_symlink() and torch.load(link, weights_only=True)["spec"]["net"] == "ann"
