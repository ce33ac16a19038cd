"""skrl's best-checkpoint rule (runners.ppo.BestCheckpoint) on hand-made
episode streams, and end to end: the best checkpoint's evaluation is the
evaluation of the modules kept at that checkpoint."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from runners import PPOConfig, RunSpec, run_group
from runners.ppo import BestCheckpoint


def _stream(steps: int, members: int, envs: int):
    return np.zeros((steps, members, envs), dtype=np.float32), np.zeros((steps, members, envs), dtype=bool)


def test_score_is_the_mean_of_the_running_100_episode_means_since_the_last_write():
    # 2 envs, rollouts of 4 steps, checkpoint every 8 steps (2 updates), write every 4.
    best = BestCheckpoint(members=1, checkpoint_interval=8, write_interval=4)
    kept = []

    def snapshot():
        kept.append(len(kept))
        return {"model": {"w": torch.tensor([[float(len(kept))]])}}

    ret, done = _stream(4, 1, 2)
    ret[1, 0, 0], done[1, 0, 0] = 10.0, True           # step 2: one episode (10)
    best.observe(ret, done, update=1, snapshot=snapshot)
    assert best.update == [None] and not kept            # step 4 is no checkpoint
    ret, done = _stream(4, 1, 2)
    ret[0, 0, :], done[0, 0, :] = (20.0, 30.0), True      # step 5: two more (20, 30)
    best.observe(ret, done, update=2, snapshot=snapshot)
    # The series was cleared at step 4; steps 5-8 each append mean(10, 20, 30) = 20.
    assert best.score[0] == 20.0 and best.update == [2] and len(kept) == 1
    ret, done = _stream(4, 1, 2)
    ret[3, 0, 1], done[3, 0, 1] = 14.0, True              # step 12: mean(10,20,30,14) = 18.5
    best.observe(ret, done, update=3, snapshot=snapshot)  # step 12 is no checkpoint (8, 16)
    ret, done = _stream(4, 1, 2)
    best.observe(ret, done, update=4, snapshot=snapshot)  # step 16: 18.5 < 20, kept stays
    assert best.score[0] == 20.0 and best.update == [2] and len(kept) == 1
    assert float(best.state["model"]["w"]) == 1.0


def test_only_the_last_100_episodes_count_and_members_are_separate():
    best = BestCheckpoint(members=2, checkpoint_interval=2, write_interval=2)
    ret, done = _stream(2, 2, 150)
    ret[0, 0], done[0, 0] = np.arange(150, dtype=np.float32), True   # member 0: 150 episodes at once
    ret[1, 1, 0], done[1, 1, 0] = -5.0, True                          # member 1: one, on step 2
    calls = []
    best.observe(ret, done, update=1, snapshot=lambda: calls.append(1) or {
        "model": {"w": torch.tensor([[1.0], [2.0]])}})
    # member 0: the deque keeps episodes 50..149 (mean 99.5) on both steps; member 1: only step 2 counts
    assert best.score.tolist() == [99.5, -5.0] and best.update == [1, 1] and calls == [1]


def test_no_finished_episode_means_no_checkpoint():
    best = BestCheckpoint(members=1, checkpoint_interval=4, write_interval=4)
    best.observe(*_stream(4, 1, 3), update=1, snapshot=lambda: {"model": {}})
    assert best.update == [None] and best.state is None


def test_run_records_the_best_checkpoints_evaluation():
    ppo = PPOConfig(envs=32, rollouts=8, updates=6, learning_epochs=2, checkpoint_interval=16, write_interval=8)
    recs = run_group(RunSpec(task="cartpole", net="snn", topology=[8], member_seeds=[0, 1], ppo=ppo))
    for r in recs:
        assert r["metrics"]["best_update"] in (2, 4, 6)
        assert np.isfinite(r["eval_return_best"]) and np.isfinite(r["eval_return"])
    # Best at the final update means the same modules: the same evaluation.
    for r in recs:
        if r["metrics"]["best_update"] == 6:
            assert r["eval_return_best"] == r["eval_return"]
    none = run_group(RunSpec(task="cartpole", net="ann", topology=[8], member_seeds=[0],
                             ppo=PPOConfig(envs=16, rollouts=8, updates=2, learning_epochs=1, checkpoint_interval=0)))
    assert none[0]["eval_return_best"] is None and none[0]["metrics"]["best_update"] is None


def test_value_scaler_can_absorb_the_returns_only():
    """ppo.value_scaler_update=returns: after one update the value scaler's
    statistics are those of the bootstrapped returns alone (count 1 + T*N)."""
    from runners.rng import member_generators
    from runners.models import build_model
    from runners.ppo import PPO, EpisodeTracker, compute_gae
    from runners.tasks import make_env

    stats = {}
    for rule in ("values_and_returns", "returns"):
        cfg = PPOConfig(envs=8, rollouts=4, learning_epochs=1, value_scaler_update=rule)
        env = make_env("cartpole", [0], cfg.envs, "cpu")
        model = build_model("ann", 1, env.obs_dim, env.act_dim, [8], member_generators([0], "cpu", salt=2))
        agent = PPO(model, cfg, env.obs_dim, "cpu", member_generators([0], "cpu", salt=3))
        tracker = EpisodeTracker(torch.zeros(1, 8), torch.zeros(1, 8), keep_finished=True)
        obs = env.reset()
        roll, obs, state = agent.collect(env, obs, model.initial_state(8, "cpu"), tracker)
        with torch.no_grad():
            _, last, _ = agent.policy(obs, state)
        returns, _ = compute_gae(roll.rewards, roll.dones, roll.values, last, cfg.discount, cfg.gae_lambda)
        agent.update(roll, obs, state)
        stats[rule] = (agent.value_scaler.count.item(), agent.value_scaler.mean.item(), returns)
    count, mean, returns = stats["returns"]
    assert count == 1 + returns.numel()
    assert mean == pytest.approx(returns.double().sum().item() / count, rel=1e-6)  # prior mean 0, weight 1
    assert stats["values_and_returns"][0] == 1 + 2 * returns.numel()


def test_a_saved_checkpoint_re_evaluates_to_the_recorded_returns(tmp_path):
    """python -m runners evaluate: model and scalers restored, the same evaluation."""
    from runners.rl import evaluate_checkpoint

    path = str(tmp_path / "policy.pt")
    ppo = PPOConfig(envs=32, rollouts=8, updates=6, learning_epochs=2, checkpoint_interval=16, write_interval=8)
    recs = run_group(RunSpec(task="cartpole", net="snn", topology=[8], member_seeds=[0, 1], ppo=ppo, checkpoint=path))
    assert evaluate_checkpoint(path) == [r["eval_return"] for r in recs]
    assert evaluate_checkpoint(path, "best") == [r["eval_return_best"] for r in recs]
    assert len(evaluate_checkpoint(path, eval_envs=4)) == 2


def test_a_member_that_diverged_keeps_the_best_checkpoint_it_had():
    best = BestCheckpoint(members=2, checkpoint_interval=2, write_interval=2)
    ret, done = _stream(2, 2, 1)
    ret[1], done[1] = 10.0, True
    best.observe(ret, done, update=1, snapshot=lambda: {"model": {"w": torch.tensor([[1.0], [1.0]])}})
    ret[1] = 50.0   # better returns for both, but member 1 diverged in this update (NaN weights)
    best.observe(ret, done, update=2, snapshot=lambda: {"model": {"w": torch.tensor([[2.0], [float("nan")]])}},
                 active=np.array([True, False]))
    assert best.update == [2, 1] and best.state["model"]["w"].flatten().tolist() == [2.0, 1.0]


def test_checkpoint_interval_must_fall_after_an_update():
    with pytest.raises(ValueError, match="multiple of ppo.rollouts"):
        run_group(RunSpec(task="cartpole", net="ann", topology=[4], member_seeds=[0],
                          ppo=PPOConfig(envs=8, rollouts=32, updates=1, learning_epochs=1)))
