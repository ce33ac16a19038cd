"""Pinned numerics: the same run gives the same bits on any x86-64 machine.

PyTorch, MKL and oneDNN choose their vector code paths per machine at run time
(an AVX-512 machine takes other kernels than an AVX2 one, and the kernels round
differently), so an unpinned run repeats itself only on the machine that ran
it. Pinned mode chooses every such path explicitly, from a baseline every
current x86-64 server has (AVX2 with FMA; docs/numerics.md):

==========================  =========================  ==========================
library                     what chooses the path      pinned to
==========================  =========================  ==========================
ATen (torch's CPU kernels)  ``ATEN_CPU_CAPABILITY``    ``avx2``
MKL (float32 matmuls)       ``MKL_CBWR``               ``AVX2,STRICT``
oneDNN                      ``ONEDNN_MAX_CPU_ISA``     ``AVX2``
inductor (fused LIF)        ``cpp.simdlen``            256 bits (AVX2)
inductor's C++ compiler     ``cpp.march``              ``x86-64-v3`` (not native)
==========================  =========================  ==========================

Each of the first three is read once per process, when the library first
runs, so :func:`pin` sets them before torch is imported: importing the
``runners`` package does it first thing, which covers every process that
trains or evaluates (sweep workers, ``python -m runners``, evaluation). The
thread count is the job's (``RunSpec.threads``); results depend on it, and it
is recorded. ``SWEEP_NUMERICS=native`` leaves every choice to the libraries.

On a CUDA device :func:`pin_cuda` adds ``torch.use_deterministic_algorithms``
and cuBLAS's fixed workspace, so that one GPU model repeats itself; GPU results
still differ from CPU results and between GPU models (the device is recorded).
"""
from __future__ import annotations

import os
import platform
import sys

MODE_ENV = "SWEEP_NUMERICS"
"""``pinned`` (the default) or ``native``: whether :func:`pin` chooses the code paths."""
MODES = ("pinned", "native")

PINNED_ENV = {
    "ATEN_CPU_CAPABILITY": "avx2",
    "MKL_CBWR": "AVX2,STRICT",
    "ONEDNN_MAX_CPU_ISA": "AVX2",
}
"""The environment of pinned mode; these override whatever the process was given."""
INDUCTOR_SIMDLEN = 256
"""The vector width inductor compiles for in pinned mode (AVX2's)."""
INDUCTOR_MARCH = "x86-64-v3"
"""The ``-march`` inductor's kernels are compiled with in pinned mode: the AVX2 +
FMA level of x86-64, where inductor's default, ``native``, would let the
compiler use whatever the machine has (AVX-512 included)."""
BASELINE_FLAGS = ("avx2", "fma")
"""The CPU flags the pinned baseline needs."""
ATEN_CAPABILITY = "AVX2"
"""What ``torch.backends.cpu.get_cpu_capability()`` reports once pinning took effect."""

_state: dict = {}
"""What :func:`pin` did in this process (``mode``, ``note``)."""


class NumericsError(RuntimeError):
    """Pinned numerics cannot hold on this machine or in this process (one line)."""


def mode() -> str:
    """The requested mode, from ``SWEEP_NUMERICS`` (default pinned)."""
    value = os.environ.get(MODE_ENV, "pinned").strip().lower() or "pinned"
    if value not in MODES:
        raise NumericsError(f"{MODE_ENV}: '{value}'; allowed: {', '.join(MODES)}")
    return value


def _cpuinfo(field: str) -> str | None:
    """The first ``field : value`` line's value in /proc/cpuinfo (None where there is none)."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith(field):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


def cpu_flags() -> set[str]:
    """The CPU's feature flags from /proc/cpuinfo (empty where there is none)."""
    return set((_cpuinfo("flags") or "").split())


def cpu_model() -> str:
    return _cpuinfo("model name") or platform.processor() or platform.machine()


def pin() -> str:
    """Choose the code paths for this process (before torch is imported).

    Never raises: where pinned mode cannot hold (an x86-64 CPU without AVX2 and
    FMA, torch already running on other choices, a bad ``SWEEP_NUMERICS``)
    the problem is kept for :func:`check`, which training calls. On another
    architecture there is nothing to pin and the mode is ``native`` (recorded
    so). Idempotent; returns the mode in effect."""
    if _state:
        return _state["mode"]
    try:
        wanted = mode()
    except NumericsError as e:
        _state.update(mode="native", note=str(e), problem=str(e))
        return "native"
    if wanted == "native":
        _state.update(mode="native", note=f"{MODE_ENV}=native")
        return "native"
    if platform.machine().lower() not in ("x86_64", "amd64"):
        _state.update(mode="native", note=f"no x86-64 baseline to pin on {platform.machine()}")
        return "native"
    flags = cpu_flags()
    missing = [f for f in BASELINE_FLAGS if flags and f not in flags]
    if missing:
        problem = (f"pinned numerics need {'+'.join(BASELINE_FLAGS)} and this CPU lacks {', '.join(missing)}; "
                   f"run with {MODE_ENV}=native (results then repeat on this machine only)")
        _state.update(mode="native", note=problem, problem=problem)
        return "native"
    os.environ.update(PINNED_ENV)
    _state.update(mode="pinned", note="")
    if "torch" in sys.modules:
        # ATen reads its capability at its first kernel, which may have run already.
        import torch

        isa = torch.backends.cpu.get_cpu_capability()
        if isa != ATEN_CAPABILITY:
            problem = (f"torch was imported before runners and chose {isa}; import runners first, "
                       f"or set {MODE_ENV}=native")
            _state.update(mode="native", note=problem, problem=problem)
    return _state["mode"]


def check() -> None:
    """Raise :class:`NumericsError` (one line) where pinned mode was asked for and does not hold."""
    if _state.get("problem"):
        raise NumericsError(_state["problem"])


def pin_compiler() -> None:
    """Pinned mode's choice for inductor (after torch is imported, before compiling)."""
    if _state.get("mode") == "pinned":
        import torch._inductor.config as inductor

        inductor.cpp.simdlen = INDUCTOR_SIMDLEN
        inductor.cpp.march = INDUCTOR_MARCH


def pin_cuda() -> None:
    """Pinned mode on a CUDA device: deterministic kernels and a fixed cuBLAS workspace."""
    if _state.get("mode") == "pinned":
        import torch

        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
        torch.use_deterministic_algorithms(True)


def summary() -> str:
    """One line: what is pinned (printed at start-up)."""
    if _state.get("mode") != "pinned":
        return f"numerics: native ({_state.get('note') or 'not pinned'}): results repeat on this machine only"
    return ("numerics: pinned (" + ", ".join(f"{k}={v}" for k, v in PINNED_ENV.items())
            + f", inductor simdlen={INDUCTOR_SIMDLEN} march={INDUCTOR_MARCH}); "
            f"set {MODE_ENV}=native to leave the choice to the libraries")


def describe(device: str = "cpu") -> dict:
    """Where this process trains: CPU, the ISA actually in use, threads, BLAS
    and its settings, versions, CUDA device, numerics mode (docs/ledger.md,
    ``runs.machine``)."""
    import mujoco
    import numpy
    import torch

    out = {
        "cpu": cpu_model(),
        "arch": platform.machine(),
        "isa": torch.backends.cpu.get_cpu_capability(),
        "numerics": _state.get("mode", "native"),
        "threads": torch.get_num_threads(),
        "interop_threads": torch.get_num_interop_threads(),
        "blas": "mkl" if torch.backends.mkl.is_available() else "other",
        "mkl_cbwr": os.environ.get("MKL_CBWR", ""),
        "onednn_max_isa": os.environ.get("ONEDNN_MAX_CPU_ISA", ""),
        "torch": torch.__version__,
        "numpy": numpy.__version__,
        "mujoco": mujoco.__version__,
        "python": platform.python_version(),
    }
    if torch.device(device).type == "cuda" and torch.cuda.is_available():
        out["cuda_device"] = torch.cuda.get_device_name(torch.device(device))
        out["cuda"] = torch.version.cuda
        out["deterministic_algorithms"] = torch.are_deterministic_algorithms_enabled()
    return out
