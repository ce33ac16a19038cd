"""A net's last hidden layer and its heads as one C kernel: the setting ``ppo.fused_layer``.

The single-hidden-layer cells of the Cartpole grid (4 inputs, widths up to
2048, 2 head columns) spend their update in passes over [B, H] activations,
a few FLOPs per element each: the K=4 first-layer product, ATen's ELU or the
LIF tick, the skinny head products and the bias sums
(docs/performance.md#the-floor). fused_layer.c computes the layer and the
heads' product, and their weight gradients, without ever writing a [B, H]
tensor in the update (the backward recomputes the activation):

- :func:`layer`, the ANN: ``b2 + elu(b1 + x W1) W2``;
- :func:`snn_layer`, the SNN: one LIF tick of ``b1 + x W1`` on the previous
  membrane, and ``b2 + s W2`` of its spikes (the heads' readout membrane
  stays in torch), for the settings :func:`snn_supported` names.

Nets it does not take whole (more than :data:`MAX_INPUTS` inputs, or several
layers: the Ant's cells, Cartpole's deep ones) give it their last layer's
pre-activation z, a matmul's output, instead: :func:`heads` (ANN) and
:func:`snn_layer` without ``w1`` compute the activation and the heads from z
and, backward, dL/dz and the heads' gradients, in place of ATen's activation,
its gradient and the two skinny head products (the heads are 2 or 9 columns
wide, where a matmul library runs far below its rate).

A deep ANN's other hidden layers take the kernel's ELU (:func:`elu`): one
pass over the matmul's output in place, about 5x faster than ATen's
``expm1``-based ELU, whose cost was 11-25% of a deep cell's update
(docs/performance.md).

Several times faster per update for the wide one-layer cells, 1.6-1.8x for
the Ant's one-layer ANN and SNN (bench/bench_roofline.py, "fused layer" column).

Numerics: the kernel sums in its own fixed order and the ANN's ``exp`` is its
own polynomial, so results agree with ATen's to float32 rounding
(tests/test_fused_layer.py) but are not the same bits, hence a setting, off
by default. Its own bits are the same on every machine: it is compiled with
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
import subprocess
import tempfile
from pathlib import Path

import torch

from . import c_compiler

SOURCE = Path(__file__).with_name("fused_layer.c")
LANES = 8
"""The kernel's vector width: H is padded to a multiple of it (zero weights add exact zeros)."""
MAX_INPUTS = 8
"""The most inputs a net may have for the models to take the kernel whole.
Its first layer is a broadcast multiply-add per input, eight rows at a time
(fused_layer.c's hidden_group), without a matmul library's packing and
register blocking, so its cost grows with the inputs faster than MKL's.
The whole-layer kernel over ATen's first layer followed by the heads kernel
(the other path), forward + backward of 8192 rows of one member
(``python bench/bench_fused_kernel.py``, BENCHMARKS.md, at 005bc44): width
256 at 4 / 16 / 32 / 60 inputs 1.22x / 0.86x / 0.82x / 0.78x, width 2048 at
4 and 60 inputs 1.69x and 0.89x, Ant-v4's 27 inputs at width 512 0.95x. So
Cartpole's 4 inputs take the whole layer, and from 16 on (Ant-v4, the Ant)
the heads path is faster."""


def takes(obs_dim: int, layers: int, device: torch.device | str) -> bool:
    """Whether a net with these inputs and hidden layers, on ``device``, takes
    the whole-layer kernel (else, on the CPU, :func:`takes_heads`)."""
    return layers == 1 and obs_dim <= MAX_INPUTS and takes_heads(device)


def takes_heads(device: torch.device | str) -> bool:
    """Whether a net on ``device`` takes the kernel for its last hidden layer's
    activation and the heads (:func:`heads`, :func:`snn_layer` from the input current)."""
    return torch.device(device).type == "cpu"


def _flags() -> list[str]:
    flags = ["-O3", "-std=c11", "-shared", "-fPIC", "-ffp-contract=off"]
    if platform.machine() in ("x86_64", "AMD64") and torch.backends.cpu.get_cpu_capability() != "DEFAULT":
        # Speed only: with contraction off each lane rounds the same at any ISA level.
        flags.append("-march=x86-64-v3")
    return flags


def _cache_dir() -> Path:
    base = os.environ.get("TORCHINDUCTOR_CACHE_DIR")
    if not base:  # inductor's own default
        try:
            user = getpass.getuser()
        except (KeyError, OSError):  # a uid without a passwd entry (some containers)
            user = str(os.getuid())
        base = str(Path(tempfile.gettempdir()) / f"torchinductor_{user}")
    return Path(base) / "sweep_fused_layer"


def build(compiler: str | None = None, flags: list[str] | None = None, folder: Path | None = None) -> Path:
    """The shared library of fused_layer.c, compiled once per source, flags and compiler.

    Raises RuntimeError with the compiler's message when it cannot be built.
    """
    cc = c_compiler.command(compiler)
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
        done = subprocess.run([*cc, *flags, "-o", str(tmp), str(SOURCE), "-lm"], capture_output=True, text=True)
        if done.returncode != 0:
            tmp.unlink(missing_ok=True)
            first = (done.stderr.strip().splitlines() or ["no message"])[0]
            raise RuntimeError(f"ppo.fused_layer: compiling {SOURCE.name} with {' '.join(cc)} failed: {first}")
        os.replace(tmp, lib)
    return lib


@functools.cache
def _library(path: str | None = None) -> ctypes.CDLL:
    lib = ctypes.CDLL(path or str(build()))
    i, p, i64, f = ctypes.c_int, ctypes.c_void_p, ctypes.c_int64, ctypes.c_float
    entries = {  # name: (argument types, result type)
        "fused_layer_forward": ([i] * 5 + [p] * 6, i),
        "fused_layer_backward": ([i] * 5 + [p] * 9, i),
        "fused_snn_forward": ([i] * 5 + [p] * 6 + [i64, i64, f, f, i, p, p, p], i),
        "fused_snn_backward": ([i] * 5 + [p] * 5 + [i64, i64, f, f, i, i, f] + [p] * 5, i),
        "fused_heads_forward": ([i] * 4 + [p] * 4, i),
        "fused_heads_backward": ([i] * 4 + [p] * 6, i),
        "fused_snn_heads_forward": ([i] * 4 + [p] * 4 + [i64, i64, f, f, i, p, p, p], i),
        "fused_snn_heads_backward": ([i] * 4 + [p] * 3 + [i64, i64, f, f, i, i, f] + [p] * 4, i),
        "fused_elu_forward": ([i64, p], None),
        "fused_elu_backward": ([i64, p, p, p], None),
    }
    for name, (args, result) in entries.items():
        # A library built from another revision's source (bench_fused_kernel.py --against) may
        # lack the newer entry points; build() always has them all.
        if hasattr(lib, name):
            fn = getattr(lib, name)
            fn.argtypes, fn.restype = args, result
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


class _Call:
    """One kernel call's shapes and operands, H padded to the lanes.

    With ``w1`` given, x is the observation [K, B, D] and the kernel computes
    the hidden layer itself (entry points ``fused_layer_*`` / ``fused_snn_*``);
    with ``w1`` and ``b1`` None, x is the hidden pre-activation z [K, B, H]
    (``fused_heads_*`` / ``fused_snn_heads_*``), and the backward's first
    gradient is dL/dz instead of dL/dW1 and dL/db1.
    """

    def __init__(self, x, w1, b1, w2, b2, snn: bool):
        self.pre = w1 is None
        self.k, self.b = x.shape[:2]
        self.h, self.o = (x if self.pre else w1).shape[-1], w2.shape[-1]
        self.hp = -(-self.h // LANES) * LANES
        head = (_padded(w2.transpose(1, 2), self.hp), b2.reshape(self.k, self.o).contiguous())
        if self.pre:
            self.dims = (self.k, self.b, self.hp, self.o)
            self.ops = (_padded(x, self.hp), *head)
        else:
            self.dims = (self.k, self.b, x.shape[-1], self.hp, self.o)
            self.ops = (x.contiguous(), _padded(w1, self.hp), _padded(b1.reshape(self.k, self.h), self.hp), *head)
        self.name = {(False, False): "fused_layer", (True, False): "fused_snn",
                     (False, True): "fused_heads", (True, True): "fused_snn_heads"}[snn, self.pre]

    def entry(self, library, direction: str):
        return getattr(_library(library), f"{self.name}_{direction}")

    def checked(self, rc: int) -> None:
        if rc == -2:
            raise MemoryError(f"fused_layer: no memory for the heads' gradient sums (dims {self.dims})")
        if rc:
            raise ValueError(f"fused_layer: shape outside the kernel's limits (dims {self.dims})")

    def grad_buffers(self, saved):
        """Empty gradients for the backward to overwrite: (dz,) or (dW1, db1), then dW2^T, db2."""
        w2t = saved[-1]
        first = (torch.empty_like(saved[0]),) if self.pre else (torch.empty_like(saved[1]), torch.empty_like(saved[2]))
        return (*first, torch.empty_like(w2t), torch.empty(w2t.shape[0], w2t.shape[1], dtype=w2t.dtype))

    def grads(self, buffers):
        """The gradients of (x, w1, b1, w2, b2) in their shapes, padding lanes dropped."""
        h = self.h
        *first, dw2t, db2 = buffers
        head = (dw2t[..., :h].transpose(1, 2), db2[:, None, :])
        if self.pre:
            return (first[0][..., :h], None, None, *head)
        return (None, first[0][..., :h], first[1][:, None, :h], *head)


class _FusedLayer(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x, w1, b1, w2, b2, library):
        call = _Call(x, w1, b1, w2, b2, snn=False)
        out = torch.empty(call.k, call.b, call.o, dtype=x.dtype)
        call.checked(call.entry(library, "forward")(*call.dims, *map(_ptr, (*call.ops, out))))
        ctx.save_for_backward(*call.ops[:-1])
        call.ops = None  # the saved tensors hold what the backward reads
        ctx.call, ctx.library = call, library
        return out

    @staticmethod
    def backward(ctx, grad):
        call, saved = ctx.call, ctx.saved_tensors
        buffers = call.grad_buffers(saved)
        call.checked(call.entry(ctx.library, "backward")(*call.dims,
                                                         *map(_ptr, (*saved, grad.contiguous(), *buffers))))
        return (*call.grads(buffers), None)


def _check_cpu_float32(*tensors) -> None:
    if any(t is not None and (t.device.type != "cpu" or t.dtype != torch.float32) for t in tensors):
        raise ValueError("fused_layer: float32 CPU tensors only")


def layer(x: torch.Tensor, w1: torch.Tensor, b1: torch.Tensor, w2: torch.Tensor, b2: torch.Tensor,
          library: str | None = None) -> torch.Tensor:
    """b2 + elu(b1 + x @ w1) @ w2 and its weight gradients in one kernel.

    x [K, B, D] (no gradient), w1 [K, D, H], b1 [K, 1, H], w2 [K, H, O],
    b2 [K, 1, O] -> [K, B, O]; float32 CPU tensors. ``library``: a built
    library's path (tests compare builds), else :func:`build`'s.
    """
    if x.requires_grad:
        raise ValueError("fused_layer: the input must not need a gradient (it is the observation)")
    _check_cpu_float32(x, w1, b1, w2, b2)
    return _FusedLayer.apply(x, w1, b1, w2, b2, library)


def heads(z: torch.Tensor, w2: torch.Tensor, b2: torch.Tensor, library: str | None = None) -> torch.Tensor:
    """b2 + elu(z) @ w2 in one kernel, for a net the whole-layer kernel does not take.

    z [K, B, H] the last hidden layer's pre-activation (a matmul's output,
    differentiable), w2 [K, H, O], b2 [K, 1, O] -> [K, B, O]. The backward
    gives dL/dz, dL/dw2 and dL/db2 without a stored elu(z), an ELU gradient
    pass or the skinny head products.
    """
    _check_cpu_float32(z, w2, b2)
    return _FusedLayer.apply(z, None, None, w2, b2, library)


class _FusedELU(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x, library):
        _library(library).fused_elu_forward(x.numel(), _ptr(x))
        ctx.mark_dirty(x)
        ctx.save_for_backward(x)
        ctx.library = library
        return x

    @staticmethod
    def backward(ctx, grad):
        (y,) = ctx.saved_tensors
        dx = torch.empty_like(y)
        _library(ctx.library).fused_elu_backward(y.numel(), _ptr(y), _ptr(grad.contiguous()), _ptr(dx))
        return dx, None


def elu(x: torch.Tensor, library: str | None = None) -> torch.Tensor:
    """ELU (alpha 1) of a hidden layer before the last, in place on x [K, B, H]
    (contiguous; a fresh affine output, as runners/dense_kernels.py's ``elu``).

    The forward is the heads' activation (the kernel's own ``exp``: not
    ATen's bits, within float32 rounding of them); the backward, from the
    output, is ATen's ``elu_backward`` formula with the same rounding. Both
    are one pass over x at memory speed, against ATen's several ns per
    element (``expm1``).
    """
    _check_cpu_float32(x)
    if not x.is_contiguous():
        raise ValueError("fused_layer.elu: a contiguous tensor only (it is written in place)")
    if torch.is_grad_enabled() and x.requires_grad:
        return _FusedELU.apply(x, library)
    _library(library).fused_elu_forward(x.numel(), _ptr(x))
    return x


SNN_SURROGATES = {"rectangular": 0, "polynomial": 1}
"""The surrogates the SNN kernel computes (fused_layer.c's enum); the others run unfused."""


def _membrane(call: _Call, v_prev: torch.Tensor) -> tuple[torch.Tensor, int, int]:
    """The previous membrane, padded like H where needed, and its member and row strides.

    A slice of the state (rows a state's width apart) is read where it lies:
    the heads kernels and the whole layer at up to ``MAX_INPUTS`` inputs
    walk it a row at a time, in memory order (fused_layer.c's ROW_INPUTS),
    where a copy into rows of its own first made a rollout step and an
    update step of the Ant SNN [256]'s heads 1.11-1.16x slower
    (``python bench/bench_fused_kernel.py``, "membrane"). Only a width that is not
    a multiple of the lanes, or a non-unit element stride, is copied."""
    if call.hp != call.h or v_prev.stride(-1) != 1:
        v_prev = _padded(v_prev, call.hp)  # zero membranes in the padding lanes never spike
    return v_prev, v_prev.stride(0), v_prev.stride(1)


class _FusedSNN(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x, w1, b1, w2, b2, v_prev, consts, library):
        call = _Call(x, w1, b1, w2, b2, snn=True)
        vp, v_member, v_row = _membrane(call, v_prev)
        decay, threshold, hard, kind, width = consts
        out = torch.empty(call.k, call.b, call.o, dtype=x.dtype)
        call.checked(call.entry(library, "forward")(*call.dims, *map(_ptr, call.ops), _ptr(vp), v_member, v_row,
                                                    decay, threshold, hard, _ptr(out), None, None))
        ctx.save_for_backward(*call.ops[:-1], vp)
        call.ops = None  # the saved tensors hold what the backward reads
        ctx.call, ctx.strides, ctx.consts, ctx.library = call, (v_member, v_row), consts, library
        return out

    @staticmethod
    def backward(ctx, grad):
        call, (*saved, vp) = ctx.call, ctx.saved_tensors
        buffers = call.grad_buffers(saved)
        call.checked(call.entry(ctx.library, "backward")(*call.dims, *map(_ptr, (*saved, vp)), *ctx.strides,
                                                         *ctx.consts, _ptr(grad.contiguous()), *map(_ptr, buffers)))
        return (*call.grads(buffers), None, None, None)


def snn_supported(cfg) -> bool:
    """Whether the SNN kernel computes a tick of these LIF settings (``SNNConfig``):
    one tick per step, plain-number constants, a surrogate it has."""
    return (cfg.ticks == 1 and cfg.surrogate in SNN_SURROGATES
            and not any(torch.is_tensor(c) for c in (cfg.decay, cfg.threshold, cfg.width)))


def snn_layer(x: torch.Tensor, w1: torch.Tensor | None, b1: torch.Tensor | None, w2: torch.Tensor,
              b2: torch.Tensor, v_prev: torch.Tensor, cfg, need_state: bool = False, count: bool = False,
              library: str | None = None):
    """One tick of an SNN's last LIF hidden layer and the heads' input current.

    x [K, B, D] the observation (no gradient) with w1 [K, D, H], b1 [K, 1, H]
    for a single-layer net; or, with w1 and b1 None, x the last layer's input
    current z [K, B, H] (a matmul's output, differentiable). v_prev [K, B, H]
    the layer's membranes (data, may be a slice of the state), w2 [K, H, O],
    b2 [K, 1, O]; ``cfg`` the LIF settings (:func:`snn_supported`). Returns
    (current [K, B, O], the new membranes [K, B, H] if ``need_state`` else
    None, each member's spike count [K] if ``count`` else None). With
    gradients enabled only the current is differentiable, so then neither
    extra may be asked for.
    """
    pre = w1 is None
    if (x.requires_grad and not pre) or v_prev.requires_grad:
        raise ValueError("fused_layer: the observation and the previous membrane must not need a gradient")
    _check_cpu_float32(x, w1, b1, w2, b2)
    if not snn_supported(cfg):
        raise ValueError(f"fused_layer: no SNN kernel for ticks={cfg.ticks}, surrogate={cfg.surrogate} "
                         "or tensor-valued LIF constants")
    consts = (float(cfg.decay), float(cfg.threshold), int(cfg.reset == "hard"), SNN_SURROGATES[cfg.surrogate],
              float(cfg.width))
    if torch.is_grad_enabled() and any(t is not None and t.requires_grad for t in (x, w1, b1, w2, b2)):
        if need_state or count:
            raise ValueError("fused_layer: the new membrane and spike counts carry no gradient; ask for them without one")
        return _FusedSNN.apply(x, w1, b1, w2, b2, v_prev, consts, library), None, None
    call = _Call(*(t if t is None else t.detach() for t in (x, w1, b1, w2, b2)), snn=True)
    vp, v_member, v_row = _membrane(call, v_prev)
    out = torch.empty(call.k, call.b, call.o, dtype=x.dtype)
    v_new = torch.empty(call.k, call.b, call.hp, dtype=x.dtype) if need_state else None
    spikes = torch.empty(call.k, dtype=torch.float64) if count else None
    call.checked(call.entry(library, "forward")(*call.dims, *map(_ptr, call.ops), _ptr(vp), v_member, v_row,
                                                *consts[:3], _ptr(out), v_new.data_ptr() if need_state else None,
                                                spikes.data_ptr() if count else None))
    return out, (v_new[..., :call.h] if need_state else None), (spikes.to(x.dtype) if count else None)
