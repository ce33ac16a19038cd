"""The MuJoCo Warp backend, run on Warp's CPU device, against the C MuJoCo one.

Marked slow: Warp compiles its kernels on first use (~1 min on 2 cores; a few
seconds from Warp's kernel cache afterwards). Warp is float32 and C MuJoCo
float64, so the two agree to ~1e-5 while the contact set is the same; a contact
that starts one substep apart (a distance crossing the margin at float32
precision) then makes them part, so the checks stay within a few steps.
"""
from __future__ import annotations

import pytest
import torch

from runners.envs import ant, ant_v4

pytest.importorskip("mujoco_warp")
pytestmark = pytest.mark.slow


def _pair(mod, envs=2):
    warp = mod.make([0], envs, "cpu", backend="warp", warp_device="cpu", dtype=torch.float64)
    cpu = mod.make([0], envs, "cpu", backend="cpu", nthread=1, dtype=torch.float64)
    return warp, cpu


def _run(warp, cpu, actions, atol_obs, atol_rew):
    for a in actions:
        ow, rw, tw, uw = warp.step(a)
        oc, rc, tc, uc = cpu.step(a)
        torch.testing.assert_close(ow, oc, atol=atol_obs, rtol=0)
        torch.testing.assert_close(rw, rc, atol=atol_rew, rtol=0)
        assert torch.equal(tw, tc) and torch.equal(uw, uc)


def test_ant_warp_matches_cpu_including_a_reset():
    warp, cpu = _pair(ant)
    torch.testing.assert_close(warp.reset(), cpu.reset(), atol=1e-6, rtol=0)  # same reset draws
    g = torch.Generator().manual_seed(0)
    acts = [torch.rand(1, 2, 8, generator=g) * 2 - 1 for _ in range(6)]
    _run(warp, cpu, acts[:3], 1e-4, 1e-4)
    # restart env 0 from the CPU's state; env 1 carries on
    mask = torch.tensor([[True, False]])
    qpos, qvel = cpu.qpos.clone(), cpu.qvel.clone()
    ow, oc = warp.set_state(qpos, qvel, mask), cpu.set_state(qpos, qvel, mask)
    torch.testing.assert_close(ow[0, 0], oc[0, 0], atol=1e-5, rtol=0)
    _run(warp, cpu, acts[3:], 1e-4, 1e-4)


def test_ant_v4_warp_matches_cpu_from_a_resting_state():
    warp, cpu = _pair(ant_v4)
    cpu.reset()
    for _ in range(40):  # let the ant land, so no contact starts during the check
        cpu.step(torch.zeros(1, 2, 8))
    qpos, qvel = cpu.qpos.clone(), cpu.qvel.clone()
    torch.testing.assert_close(warp.set_state(qpos, qvel), cpu.set_state(qpos, qvel),
                               atol=1e-6, rtol=0)
    g = torch.Generator().manual_seed(0)
    _run(warp, cpu, [0.2 * (torch.rand(1, 2, 8, generator=g) * 2 - 1) for _ in range(3)],
         1e-3, 1e-3)
