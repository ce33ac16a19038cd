"""runners/render.py: the frames match the state they draw, the rollout is the
evaluation's own episode, and the command writes a GIF or a PNG strip. Tiny:
a few frames at a small size."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from PIL import Image

from runners import PPOConfig, RunSpec, run_group
from runners import render


@pytest.fixture(scope="module")
def cartpole_checkpoint(tmp_path_factory):
    path = tmp_path_factory.mktemp("ckpt") / "policy.pt"
    ppo = PPOConfig(envs=16, rollouts=8, updates=4, learning_epochs=1, eval_envs=1,
                    checkpoint_interval=16, write_interval=8)
    recs = run_group(RunSpec(task="cartpole", net="snn", topology=[8], member_seeds=[0, 1], ppo=ppo,
                             checkpoint=str(path)))
    return path, recs


def _brown_columns(frame: np.ndarray) -> np.ndarray:
    """Columns of the pole's pixels (matplotlib's tab:brown, #8c564b)."""
    brown = (np.abs(frame.astype(int) - (0x8C, 0x56, 0x4B)).sum(-1) < 30)
    return np.nonzero(brown)[1]


def test_cartpole_frames_draw_the_state():
    upright, tilted, moved = render.cartpole_frames(
        np.array([[0.0, 0, 0, 0], [0.0, 0, math.pi / 4, 0], [1.5, 0, 0, 0]]), height=60, width=120)
    assert upright.shape == (60, 120, 3) and upright.dtype == np.uint8
    # x-range -3.4..3.4 over 120 px: 17.6 px per metre, x = 0 at column 60
    assert abs(_brown_columns(upright).mean() - 60) < 2
    assert _brown_columns(tilted).max() > 60 + 0.6 * 17.6  # the pole leans right (+theta), sin(45°) m
    assert abs(_brown_columns(moved).mean() - (60 + 1.5 * 120 / 6.8)) < 2


def test_rollout_is_the_evaluation_episode(cartpole_checkpoint):
    path, recs = cartpole_checkpoint
    spec, agent, which = render.load_policy(path)
    assert which == "best"  # the run has a best checkpoint, so that is the default
    spec, agent, _ = render.load_policy(path, "final")
    for m, rec in enumerate(recs):
        r = render.rollout(spec, agent, seed=rec["seed"], frames=1000, stride=1)
        # eval_envs=1: the evaluation is this one episode, so its return is the run's eval_return
        assert r.done and r.episode_return == pytest.approx(rec["eval_return"], rel=1e-5)
        assert r.steps == len(r.states) and r.dt == pytest.approx(1 / 60)
    with pytest.raises(ValueError, match="seed: 7; allowed: 0, 1"):
        render.rollout(spec, agent, seed=7)


def test_command_writes_a_gif_and_a_strip(cartpole_checkpoint, tmp_path, capsys):
    from runners.__main__ import main

    path, _ = cartpole_checkpoint
    assert main(["evaluate", f"checkpoint={path}", f"video={tmp_path / 'p.gif'}", "seed=1", "frames=3"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert (out["seed"], out["which"], out["task"]) == (1, "best", "cartpole")
    gif = Image.open(tmp_path / "p.gif")
    assert gif.n_frames == out["frames"] <= 3 and gif.size == (240, 180)
    assert gif.info["duration"] == 100  # 6 control steps of 1/60 s: simulated speed
    info = render.render_checkpoint(path, tmp_path / "s.png", "final", frames=3, height=20, width=30)
    strip = Image.open(tmp_path / "s.png")
    assert strip.size == (30 * info["frames"] + 4 * (info["frames"] - 1), 20)
    with pytest.raises(SystemExit):
        main(["evaluate", f"checkpoint={path}", f"video={tmp_path / 'p.mp4'}"])
    assert "allowed suffixes: .gif, .png" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["evaluate", f"checkpoint={path}", f"video={tmp_path / 'p.gif'}", "envs=4"])
    assert "envs: not with video" in capsys.readouterr().err


def test_mujoco_frames_offscreen():
    """Ant-v4 through MuJoCo's offscreen renderer (EGL here: runners.render sets it,
    and binds it even though the test imports mujoco itself)."""
    import mujoco

    from runners.envs.ant_v4 import gymnasium_ant_xml

    model = mujoco.MjModel.from_xml_path(gymnasium_ant_xml())
    stand = model.qpos0.copy()
    turned = stand.copy()
    turned[3:7] = (math.cos(math.pi / 8), 0.0, 0.0, math.sin(math.pi / 8))  # 45 degrees of yaw
    try:
        a, b, a2 = render.mujoco_frames(model, np.stack([stand, turned, stand]), height=48, width=64)
    except RuntimeError as e:  # no OpenGL backend on this machine: say so, do not pass
        pytest.skip(str(e))
    assert a.shape == (48, 64, 3) and a.std() > 5  # a picture, not a blank
    assert np.array_equal(a, a2) and not np.array_equal(a, b)  # the frame is a function of qpos
