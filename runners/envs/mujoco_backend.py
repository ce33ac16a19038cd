"""Batched MuJoCo physics behind one small interface, on CPU threads or on Warp.

Both MuJoCo tasks (``ant``, ``ant_v4``) compute observations and rewards as
torch functions of the tensors a backend exposes, so the same task code runs
on either backend:

- ``cpu``: ``mujoco.batch.Batch`` (MuJoCo's own multithreaded batch stepping).
  Chosen over ``mujoco.rollout`` because it keeps each simulation's state and
  solver warm-start between calls, steps without the GIL, exposes live numpy
  views (wrapped here as zero-copy float64 torch tensors) and resets selected
  simulations; ``bench/bench_ant_env.py`` measures the two.
- ``warp``: MuJoCo Warp (``mujoco_warp``), float32, on a CUDA device; its arrays
  are wrapped zero-copy as torch tensors on the same device. Warp can also run
  on the CPU (slowly, ~40 s first compile) for testing this code path only:
  pass ``warp_device="cpu"`` explicitly.

Simulations are flat: ``nsim = members * envs``, member-major (sim = k * N + n).
The env reshapes the views to ``[members, envs, ...]``.

Derived fields (``xpos``, ``sensordata``) follow ``mj_step``: after ``step`` they
describe the state before the last substep. After ``reset`` the reset rows are
recomputed at their new state (``mj_forward``); other rows' derived fields are
then unspecified (Warp's forward runs over all worlds), so an env reads what it
needs from them before resetting.
"""
from __future__ import annotations

import os
import warnings

import mujoco
import numpy as np
import torch

BACKENDS = ("cpu", "warp")


def _torch_view(a: np.ndarray) -> torch.Tensor:
    """Zero-copy torch view of a live Batch array (read-only outputs included:
    torch warns on non-writable arrays, but we only read those)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return torch.from_numpy(a)


class CpuBackend:
    """``mujoco.batch.Batch`` of ``nsim`` simulations on ``nthread`` threads.

    Views (float64, live, CPU): qpos [S, nq], qvel [S, nv], xpos [S, nbody, 3],
    sensordata [S, nsensordata].
    """

    device = torch.device("cpu")
    dtype = torch.float64
    resumable = True
    """Mid-run checkpoints capture its whole state (:meth:`state_dict`)."""

    def __init__(self, model: mujoco.MjModel, nsim: int, nstep: int, nthread: int):
        from mujoco import batch

        self.model, self.nsim, self.nstep = model, nsim, nstep
        self.nthread = nthread if nthread > 0 else (os.cpu_count() or 1)
        self.batch = batch.Batch(model, nsim=nsim, nthread=self.nthread)
        b = self.batch
        # Bind every field before the first call: derived fields are only
        # copied out by calls made after they are bound.
        self._qpos, self._qvel, self._ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
        self._xpos = b.bind("xpos")
        self._sensordata = b.bind("sensordata") if model.nsensordata else None
        self.qpos, self.qvel = torch.from_numpy(self._qpos), torch.from_numpy(self._qvel)
        self.ctrl = torch.from_numpy(self._ctrl)
        self.xpos = _torch_view(self._xpos)
        self.sensordata = (_torch_view(self._sensordata) if self._sensordata is not None
                           else torch.zeros(nsim, 0, dtype=torch.float64))

    def state_dict(self) -> dict:
        """Every simulation's mjSTATE_INTEGRATION row ([S, nstate] float64):
        time, qpos, qvel, act, the solver's warm start, controls, applied
        forces, mocap and plugin state, which is all a later step reads (the
        batch's derived fields are recomputed by it)."""
        return {"state": torch.from_numpy(self.batch.state.copy())}

    def load_state_dict(self, state: dict) -> None:
        saved = state["state"]
        if tuple(saved.shape) != self.batch.state.shape:
            raise ValueError(f"physics state of shape {tuple(saved.shape)}; this batch holds {self.batch.state.shape}")
        self.batch.state[:] = saved.numpy()

    def step(self, ctrl: torch.Tensor) -> None:
        """ctrl: [S, nu]. Advances every simulation by ``nstep`` substeps."""
        self.ctrl.copy_(ctrl)
        self.batch.step(nstep=self.nstep)

    def reset(self, mask: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None:
        """Reset the rows where mask [S] is true to fresh data (time 0, zero
        warm-start and controls, as mj_resetData) with state (qpos [S, nq],
        qvel [S, nv]) taken from those rows, then mj_forward them."""
        ids = mask.nonzero().squeeze(1).numpy()
        if ids.size == 0:
            return
        self.batch.reset(ids, stage=mujoco.mjtStage.mjSTAGE_NONE)
        self._qpos[ids] = qpos[ids].to(torch.float64).numpy()
        self._qvel[ids] = qvel[ids].to(torch.float64).numpy()
        self.batch.forward(ids)


class WarpBackend:
    """MuJoCo Warp over ``nsim`` worlds on ``warp_device`` (float32).

    Views (float32, live, on the Warp device): qpos [S, nq], qvel [S, nv],
    xpos [S, nbody, 3], sensordata [S, nsensordata]. On CUDA the ``nstep``
    substeps are captured once as a CUDA graph.
    """

    dtype = torch.float32
    resumable = False
    NOT_RESUMABLE = ("mid-run checkpoints of backend=warp are not implemented: its solver state is not "
                     "captured; the job restarts from update 0")

    def __init__(self, model: mujoco.MjModel, nsim: int, nstep: int, warp_device: str,
                 nconmax: int | None = None, njmax: int | None = None):
        try:
            import mujoco_warp as mjw
            import warp as wp
        except ImportError as e:  # pragma: no cover - depends on the install
            raise RuntimeError("backend=warp needs the mujoco-warp package "
                               "(pip install mujoco-warp)") from e
        wp.config.quiet = True
        wp.init()
        self.mjw, self.wp = mjw, wp
        self.model, self.nsim, self.nstep = model, nsim, nstep
        self.wdev = wp.get_device(warp_device)
        with wp.ScopedDevice(self.wdev):
            self.m = mjw.put_model(model)
            data = mujoco.MjData(model)
            self.d = mjw.put_data(model, data, nworld=nsim, nconmax=nconmax, njmax=njmax)
        d = self.d
        self.qpos, self.qvel = wp.to_torch(d.qpos), wp.to_torch(d.qvel)
        self.ctrl = wp.to_torch(d.ctrl)
        self.xpos = wp.to_torch(d.xpos)
        self.sensordata = wp.to_torch(d.sensordata)
        self.device = self.qpos.device
        self._mask = torch.zeros(nsim, dtype=torch.bool, device=self.device)
        self._wmask = wp.from_torch(self._mask)
        self._graph = None

    def state_dict(self) -> dict:
        raise NotImplementedError(self.NOT_RESUMABLE)

    def load_state_dict(self, state: dict) -> None:
        raise NotImplementedError(self.NOT_RESUMABLE)

    def _substeps(self) -> None:
        for _ in range(self.nstep):
            self.mjw.step(self.m, self.d)

    def _torch_stream(self):
        return self.wp.stream_from_torch(torch.cuda.current_stream(self.device))

    def _after_torch(self) -> None:
        """Order the Warp stream after torch's pending work on the shared arrays."""
        if self.wdev.is_cuda:
            self.wp.get_stream(self.wdev).wait_stream(self._torch_stream())

    def _before_torch(self) -> None:
        """Order torch's stream after the Warp work just queued."""
        if self.wdev.is_cuda:
            self._torch_stream().wait_stream(self.wp.get_stream(self.wdev))

    def step(self, ctrl: torch.Tensor) -> None:
        """ctrl: [S, nu] on the Warp device."""
        self.ctrl.copy_(ctrl)
        wp = self.wp
        with wp.ScopedDevice(self.wdev):
            self._after_torch()
            if self._graph is None:
                # A real step; on CUDA it also loads every kernel, which a
                # capture cannot do. Then record (not run) the substeps once.
                self._substeps()
                if self.wdev.is_cuda:
                    with wp.ScopedCapture() as capture:
                        self._substeps()
                    self._graph = capture.graph
            else:
                wp.capture_launch(self._graph)
            self._before_torch()

    def reset(self, mask: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None:
        """As :meth:`CpuBackend.reset`, without a host sync: masked writes, then
        one forward over all worlds (MuJoCo Warp has no per-world forward)."""
        self._mask.copy_(mask)
        m = self._mask[:, None]
        with self.wp.ScopedDevice(self.wdev):
            self._after_torch()
            self.mjw.reset_data(self.m, self.d, reset=self._wmask)
            self._before_torch()
            self.qpos.copy_(torch.where(m, qpos.to(self.qpos.dtype), self.qpos))
            self.qvel.copy_(torch.where(m, qvel.to(self.qvel.dtype), self.qvel))
            self._after_torch()
            self.mjw.forward(self.m, self.d)
            self._before_torch()


def make_backend(model: mujoco.MjModel, nsim: int, nstep: int, backend: str = "cpu",
                 nthread: int = 0, device: torch.device | str = "cpu",
                 warp_device: str | None = None, nconmax: int | None = None,
                 njmax: int | None = None):
    """Build the physics backend for ``nsim`` simulations of ``model``.

    backend: ``cpu`` (mujoco.batch on ``nthread`` threads, 0 = all cores) or
    ``warp``. For ``warp`` the Warp device is the torch ``device`` when it is
    CUDA; without CUDA it is an error unless ``warp_device="cpu"`` is given
    explicitly (testing only: ~700 env-steps/s).
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown MuJoCo backend '{backend}'; allowed: {', '.join(BACKENDS)}")
    if backend == "cpu":
        return CpuBackend(model, nsim, nstep, nthread)
    device = torch.device(device)
    if warp_device is None:
        if device.type != "cuda" or not torch.cuda.is_available():
            raise RuntimeError(
                "backend=warp needs a CUDA device (device='cuda', and torch.cuda.is_available() "
                f"is {torch.cuda.is_available()}); to test the Warp code path on the CPU, "
                "pass warp_device='cpu' explicitly (slow: for tests only)")
        warp_device = f"cuda:{device.index or 0}"
    return WarpBackend(model, nsim, nstep, warp_device, nconmax=nconmax, njmax=njmax)
