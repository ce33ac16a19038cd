"""Batched Ant-v4 against Gymnasium's own Ant-v4 as the oracle."""
from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch

from runners.envs import ant_v4

gym = pytest.importorskip("gymnasium")


def _gym_ant(seed: int):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "Ant-v4 is out of date"
        env = gym.make("Ant-v4")
    obs, _ = env.reset(seed=seed)
    return env, obs


def _copy_state(ours, gyms, rows):
    """Put our envs in `rows` into the exact state of the matching Gymnasium envs."""
    n = len(gyms)
    qpos = torch.zeros(1, n, 15, dtype=torch.float64)
    qvel = torch.zeros(1, n, 14, dtype=torch.float64)
    mask = torch.zeros(1, n, dtype=torch.bool)
    for i in rows:
        qpos[0, i] = torch.from_numpy(gyms[i].unwrapped.data.qpos.copy())
        qvel[0, i] = torch.from_numpy(gyms[i].unwrapped.data.qvel.copy())
        mask[0, i] = True
    return ours.set_state(qpos, qvel, mask)


def test_matches_gymnasium_over_a_full_episode_with_termination_and_reset():
    # env 0: gentle actions, survives to the 1000-step time limit;
    # env 1: full random actions, terminates (z > 1) and is reset several times.
    scales = [0.3, 1.0]
    gyms, first = zip(*[_gym_ant(seed) for seed in (11, 12)])
    ours = ant_v4.make([0], len(gyms), "cpu", nthread=1, dtype=torch.float64)
    ours.reset()
    obs = _copy_state(ours, gyms, range(len(gyms)))
    np.testing.assert_allclose(obs[0].numpy(), np.stack(first), atol=1e-6, rtol=0)
    rng = np.random.default_rng(0)
    terminations = truncations = 0
    for t in range(1000):
        a = np.stack([s * rng.uniform(-1, 1, 8) for s in scales])
        obs, rew, term, trunc = ours.step(torch.from_numpy(a)[None])
        for i, g in enumerate(gyms):
            g_obs, g_rew, g_term, g_trunc, _ = g.step(a[i])
            assert (bool(term[0, i]), bool(trunc[0, i])) == (g_term, g_trunc), (t, i)
            assert abs(rew[0, i].item() - g_rew) < 1e-6, (t, i)
            if g_term or g_trunc:
                # the ended episode's last observation is kept; obs already restarted
                np.testing.assert_allclose(ours.final_obs[0, i].numpy(), g_obs, atol=1e-6, rtol=0)
                assert ours.steps[0, i] == 0
                terminations += g_term
                truncations += g_trunc
                g_obs, _ = g.reset(seed=1000 + t)
                obs = _copy_state(ours, gyms, [i])
            np.testing.assert_allclose(obs[0, i].numpy(), g_obs, atol=1e-6, rtol=0)
    assert terminations >= 1 and truncations == 1


def test_reset_distribution_is_gymnasiums():
    env = ant_v4.make([3], 2000, "cpu", nthread=1, dtype=torch.float64)
    obs = env.reset()
    qpos0 = torch.from_numpy(env.model.qpos0)
    dq = env.qpos - qpos0
    assert dq.abs().max() <= 0.1 and dq.abs().max() > 0.099
    assert abs(dq.mean().item()) < 0.005 and abs(dq.var().item() - 0.01 / 3) < 5e-4  # U(-0.1, 0.1)
    assert abs(env.qvel.std().item() - 0.1) < 0.003 and abs(env.qvel.mean().item()) < 0.003
    assert torch.equal(obs, torch.cat([env.qpos[..., 2:], env.qvel], -1))


def test_shapes_dtypes_and_member_equivalence():
    # member 1 of a 2-member env behaves exactly like a 1-member env of its seed,
    # resets (terminations under full random actions) included
    pair = ant_v4.make([4, 9], 3, "cpu", nthread=2)
    single = ant_v4.make([9], 3, "cpu", nthread=1)
    o2, o1 = pair.reset(), single.reset()
    assert o2.shape == (2, 3, 27) and o2.dtype == torch.float32
    assert torch.equal(o2[1], o1[0])
    g = torch.Generator().manual_seed(0)
    dones = 0
    for _ in range(60):
        a = torch.rand(2, 3, 8, generator=g) * 2 - 1
        o2, r2, te2, tr2 = pair.step(a)
        o1, r1, te1, tr1 = single.step(a[1:])
        assert r2.shape == (2, 3) and te2.dtype == torch.bool and tr2.dtype == torch.bool
        assert torch.equal(o2[1], o1[0]) and torch.equal(r2[1], r1[0])
        assert torch.equal(te2[1], te1[0]) and torch.equal(pair.final_obs[1], single.final_obs[0])
        dones += int(te1.sum())
    assert dones >= 1


def test_actions_are_clipped():
    a = ant_v4.make([0], 2, "cpu", nthread=1)
    b = ant_v4.make([0], 2, "cpu", nthread=1)
    a.reset(), b.reset()
    u = torch.linspace(-3, 3, 16).reshape(1, 2, 8)
    oa, ra, *_ = a.step(u)
    ob, rb, *_ = b.step(u.clamp(-1, 1))
    assert torch.equal(oa, ob) and torch.equal(ra, rb)


def test_warp_without_cuda_is_a_clear_error():
    if torch.cuda.is_available():
        pytest.skip("CUDA present")
    with pytest.raises(RuntimeError, match="CUDA"):
        ant_v4.make([0], 2, "cpu", backend="warp")
    with pytest.raises(ValueError, match="backend"):
        ant_v4.make([0], 2, "cpu", backend="gpu")
