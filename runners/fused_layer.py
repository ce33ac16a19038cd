"""One hidden ELU layer and the heads as one C kernel: the setting ``ppo.fused_layer``.

The single-hidden-layer ANN cells of the Cartpole grid (4 inputs, widths up
to 2048, 2 head columns) spend their update in passes over [B, H]
activations, a few FLOPs per element each: ATen's ELU, the K=4 first-layer
product, the skinny head products and the bias sums (docs/performance.md,
"Where the update's time goes"). fused_layer.c computes
``b2 + elu(b1 + x W1) W2`` and its weight gradients without ever writing a
[B, H] tensor (the backward recomputes the activation), several times faster
for those cells (bench/bench_roofline.py, "fused layer" column).

Numerics: the kernel evaluates ``exp`` with its own polynomial and sums in
its own fixed order, so its results agree with ATen's to float32 rounding
(tests/test_fused_layer.py: against a float64 peer, as close as ATen's own
float32 path) but are not the same bits, hence a setting, off by default.
Its own bits are the same on every machine: it is compiled with
``-ffp-contract=off`` and written without any reduction whose order depends
on the vector width, so every operation rounds as written.

The kernel is built with the system's C compiler (``$CC``, else ``cc``) the
first time a process needs it, into the compile cache the sweep gives its
jobs (``compile_cache``; ``TORCHINDUCTOR_CACHE_DIR``), keyed by a hash of the
source, flags and compiler, so later jobs load the built library. Only CPU
tensors of float32 and an observation that needs no gradient are supported.
"""
from __future__ import annotations

import ctypes
import functools
import getpass
import hashlib
import os
import platform
import shlex
import subprocess
import tempfile
from pathlib import Path

import torch

SOURCE = Path(__file__).with_name("fused_layer.c")
LANES = 8
"""The kernel's vector width: H is padded to a multiple of it (zero weights add exact zeros)."""


def _flags() -> list[str]:
    flags = ["-O3", "-std=c11", "-shared", "-fPIC", "-ffp-contract=off"]
    if platform.machine() in ("x86_64", "AMD64") and torch.backends.cpu.get_cpu_capability() != "DEFAULT":
        # Speed only: with contraction off each lane rounds the same at any ISA level.
        flags.append("-march=x86-64-v3")
    return flags


def _cache_dir() -> Path:
    base = os.environ.get("TORCHINDUCTOR_CACHE_DIR") or str(Path(tempfile.gettempdir()) / f"torchinductor_{getpass.getuser()}")
    return Path(base) / "sweep_fused_layer"


def build(compiler: str | None = None, flags: list[str] | None = None, folder: Path | None = None) -> Path:
    """The shared library of fused_layer.c, compiled once per source, flags and compiler.

    Raises RuntimeError with the compiler's message when it cannot be built.
    """
    cc = shlex.split(compiler or os.environ.get("CC") or "cc")
    flags = _flags() if flags is None else flags
    try:
        version = subprocess.run([*cc, "--version"], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError) as exc:
        raise RuntimeError(f"ppo.fused_layer needs a C compiler: {' '.join(cc)} --version failed ({exc})") from None
    key = hashlib.sha256("\0".join([SOURCE.read_text(), *flags, version]).encode()).hexdigest()[:16]
    folder = folder or _cache_dir()
    lib = folder / f"fused_layer-{key}.so"
    if not lib.exists():
        folder.mkdir(parents=True, exist_ok=True)
        # Built under a private name and renamed into place, so a job that
        # starts while another builds never loads a half-written library.
        tmp = folder / f".fused_layer-{key}.{os.getpid()}.so"
        done = subprocess.run([*cc, *flags, "-o", str(tmp), str(SOURCE)], capture_output=True, text=True)
        if done.returncode != 0:
            tmp.unlink(missing_ok=True)
            first = (done.stderr.strip().splitlines() or ["no message"])[0]
            raise RuntimeError(f"ppo.fused_layer: compiling {SOURCE.name} with {' '.join(cc)} failed: {first}")
        os.replace(tmp, lib)
    return lib


@functools.cache
def _library(path: str | None = None) -> ctypes.CDLL:
    lib = ctypes.CDLL(path or str(build()))
    i, p = ctypes.c_int, ctypes.c_void_p
    lib.fused_layer_forward.argtypes = [i] * 5 + [p] * 6
    lib.fused_layer_backward.argtypes = [i] * 5 + [p] * 9
    lib.fused_layer_forward.restype = lib.fused_layer_backward.restype = i
    return lib


@functools.cache
def available() -> bool:
    """Whether the kernel builds and loads here (tried once per process)."""
    try:
        _library(None)
    except (RuntimeError, OSError):
        return False
    return True


def _ptr(t: torch.Tensor) -> ctypes.c_void_p:
    return ctypes.c_void_p(t.data_ptr())


def _padded(t: torch.Tensor, h: int) -> torch.Tensor:
    """t [..., H] zero-padded on its last dimension to h, contiguous."""
    if t.shape[-1] == h:
        return t.contiguous()
    return torch.nn.functional.pad(t, (0, h - t.shape[-1])).contiguous()


class _FusedLayer(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x, w1, b1, w2, b2, library):
        k, b, d = x.shape
        h, o = w1.shape[-1], w2.shape[-1]
        hp = -(-h // LANES) * LANES
        x = x.contiguous()
        w1p, b1p = _padded(w1, hp), _padded(b1.reshape(k, h), hp)
        w2t = _padded(w2.transpose(1, 2), hp)
        b2c = b2.reshape(k, o).contiguous()
        out = torch.empty(k, b, o, dtype=x.dtype)
        lib = _library(library)
        if lib.fused_layer_forward(k, b, d, hp, o, *map(_ptr, (x, w1p, b1p, w2t, b2c, out))):
            raise ValueError(f"fused_layer: shape outside the kernel's limits (inputs {d}, outputs {o})")
        ctx.save_for_backward(x, w1p, b1p, w2t)
        ctx.h, ctx.library = h, library
        return out

    @staticmethod
    def backward(ctx, grad):
        x, w1p, b1p, w2t = ctx.saved_tensors
        k, b, d = x.shape
        hp, o, h = w1p.shape[-1], w2t.shape[1], ctx.h
        grad = grad.contiguous()
        dw1, db1, dw2t = torch.empty_like(w1p), torch.empty_like(b1p), torch.empty_like(w2t)
        db2 = torch.empty(k, o, dtype=grad.dtype)
        _library(ctx.library).fused_layer_backward(
            k, b, d, hp, o, *map(_ptr, (x, w1p, b1p, w2t, grad, dw1, db1, dw2t, db2)))
        return (None, dw1[..., :h], db1[:, None, :h], dw2t[..., :h].transpose(1, 2),
                db2[:, None, :], None)


def layer(x: torch.Tensor, w1: torch.Tensor, b1: torch.Tensor, w2: torch.Tensor, b2: torch.Tensor,
          library: str | None = None) -> torch.Tensor:
    """b2 + elu(b1 + x @ w1) @ w2 and its weight gradients in one kernel.

    x [K, B, D] (no gradient), w1 [K, D, H], b1 [K, 1, H], w2 [K, H, O],
    b2 [K, 1, O] -> [K, B, O]; float32 CPU tensors. ``library``: a built
    library's path (tests compare builds), else :func:`build`'s.
    """
    if x.requires_grad:
        raise ValueError("fused_layer: the input must not need a gradient (it is the observation)")
    if any(t.device.type != "cpu" or t.dtype != torch.float32 for t in (x, w1, b1, w2, b2)):
        raise ValueError("fused_layer: float32 CPU tensors only")
    return _FusedLayer.apply(x, w1, b1, w2, b2, library)
