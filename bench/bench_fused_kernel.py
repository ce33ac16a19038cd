"""The fused layer's kernels (runners/fused_layer.c) against the paths they replace, per shape.

bench_roofline.py times whole updates; this one times the kernel calls
themselves, forward and backward, for one member on one thread, at the
shapes the models send them (8192 rows, a CPU chunk):

- the whole-layer kernel (``fused_layer.layer``) against ATen's first layer
  followed by the heads kernel (``heads(baddbmm(...))``, the path a net with
  more than ``fused_layer.MAX_INPUTS`` inputs takes) and against ATen alone:
  the numbers behind ``MAX_INPUTS``;
- the SNN's whole layer (``fused_layer.snn_layer`` with ``w1``), its membrane a
  slice of the state as in a run: the rollout's forward (with the new
  membrane) and the update's forward + backward;
- the heads kernels' forward (ANN and SNN, from a given pre-activation);
- the SNN heads' membrane, a slice of the state read in place against
  copied into rows of its own first;
- the hidden layers' ELU (``fused_layer.elu``, forward in place and
  backward) against ATen's (``elu_`` and its ``elu_backward``);
- with ``--against REV``, every one of them also with the kernel source at
  git revision REV, built in the same run: the speed-up of a change to the
  kernel, and whether it kept the bits (the outputs and gradients compared).

Each arm is the minimum of ``--reps`` interleaved calls (CPU time of this
process), so work beside the benchmark inflates all arms alike.

    python bench/bench_fused_kernel.py [--against REV] [--reps 25]
"""
from __future__ import annotations

import argparse
import ctypes
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import runners  # noqa: E402,F401  (pins the numerics before torch loads)
import torch  # noqa: E402

from bench.common import fastest, machine_line, set_threads  # noqa: E402
from runners import fused_layer  # noqa: E402
from runners.memory import keep_freed_memory  # noqa: E402
from runners.spec import SNNConfig  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ROWS = 8192
LAYERS = [(4, 256, 2), (16, 256, 2), (27, 512, 9), (32, 256, 9), (60, 256, 9), (4, 2048, 2), (60, 2048, 9)]
"""(inputs, width, head outputs) of the whole layer: Cartpole's 4 inputs and 2 outputs, Ant-v4's 27
and the Ant's 60 inputs with 9 outputs (8 action means and the value)."""
SNN_LAYERS = [(4, 256, 2), (4, 2048, 2)]
"""(inputs, width, head outputs) of the SNN's whole layer: Cartpole's [256] and [2048] cells."""
HEADS = [(256, 9), (1024, 2)]
"""(width, outputs) of the heads kernels: the Ant's [256] cells, Cartpole's deep [1024] ones."""
ELU_WIDTHS = [256, 1024]
"""Widths of the hidden ELU: the Ant's and Cartpole's [256, ...] cells, Cartpole's [1024, 1024]."""


def build_at(rev: str, folder: Path) -> str:
    """The kernel library built from runners/fused_layer.c as of git revision ``rev``."""
    src = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:runners/fused_layer.c"], capture_output=True,
                         text=True, check=True).stdout
    path = folder / "fused_layer_at_rev.c"
    path.write_text(src)
    saved = fused_layer.SOURCE
    fused_layer.SOURCE = path
    try:
        return str(fused_layer.build(folder=folder))
    finally:
        fused_layer.SOURCE = saved


def layer_arms(d: int, h: int, o: int, libs: dict[str, str | None]) -> tuple[dict, dict]:
    """Forward + backward of one layer by each library and by the two ATen paths; and each
    library's outputs and gradients (for the bits check)."""
    g = torch.Generator().manual_seed(d * 7 + h + o)
    x = torch.randn(1, ROWS, d, generator=g)
    w1 = (torch.randn(1, d, h, generator=g) / d ** 0.5).requires_grad_()
    b1 = (torch.randn(1, 1, h, generator=g) * 0.3).requires_grad_()
    w2 = (torch.randn(1, h, o, generator=g) / h ** 0.5).requires_grad_()
    b2 = (torch.randn(1, 1, o, generator=g) * 0.3).requires_grad_()
    grad = torch.randn(1, ROWS, o, generator=g)
    params = (w1, b1, w2, b2)

    def both(forward):
        def run():
            out = forward()
            return (out, *torch.autograd.grad(out, params, grad))
        return run

    arms, results = {}, {}
    for name, lib in libs.items():
        arms[f"whole layer ({name})"] = both(lambda lib=lib: fused_layer.layer(x, *params, library=lib))
        results[name] = arms[f"whole layer ({name})"]()
    arms["ATen layer + heads kernel"] = both(lambda: fused_layer.heads(torch.baddbmm(b1, x, w1), w2, b2))
    arms["ATen"] = both(lambda: torch.baddbmm(b2, torch.nn.functional.elu(torch.baddbmm(b1, x, w1)), w2))
    return arms, results


def snn_layer_arms(d: int, h: int, o: int, libs: dict[str, str | None]) -> tuple[dict, dict]:
    """The SNN's whole layer by each library, the membrane a slice of a state [B, H + O] (the
    heads' membranes beside it, as the model stores them): a rollout step's forward, and an
    update's forward + backward."""
    g = torch.Generator().manual_seed(d * 7 + h + o)
    x = torch.randn(1, ROWS, d, generator=g)
    params = [(torch.randn(1, d, h, generator=g) / d ** 0.5).requires_grad_(),
              (torch.randn(1, 1, h, generator=g) * 0.3).requires_grad_(),
              (torch.randn(1, h, o, generator=g) / h ** 0.5).requires_grad_(),
              (torch.randn(1, 1, o, generator=g) * 0.3).requires_grad_()]
    v = torch.randn(1, ROWS, h + o, generator=g)[..., :h]
    grad = torch.randn(1, ROWS, o, generator=g)
    cfg = SNNConfig()

    def rollout(lib):
        with torch.no_grad():
            out, v_new, count = fused_layer.snn_layer(x, *(p.detach() for p in params), v, cfg, need_state=True,
                                                      count=True, library=lib)
        return out, v_new, count

    def update(lib):
        out = fused_layer.snn_layer(x, *params, v, cfg, library=lib)[0]
        return (out, *torch.autograd.grad(out, params, grad))

    arms, results = {}, {}
    for name, lib in libs.items():
        arms[f"SNN rollout forward ({name})"] = lambda lib=lib: rollout(lib)
        arms[f"SNN forward + backward ({name})"] = lambda lib=lib: update(lib)
        results[name] = rollout(lib) + update(lib)
    return arms, results


def heads_arms(h: int, o: int, libs: dict[str, str | None]) -> tuple[dict, dict]:
    """The heads kernels by each library: the forward (ANN; SNN with the new membrane, as a
    rollout step) and the backward (dL/dz and the heads' gradients, as an update's)."""
    g = torch.Generator().manual_seed(h + o)
    z = torch.randn(1, ROWS, h, generator=g)
    w2 = torch.randn(1, h, o, generator=g) / h ** 0.5
    b2 = torch.randn(1, 1, o, generator=g) * 0.3
    v = torch.randn(1, ROWS, h, generator=g)
    grad = torch.randn(1, ROWS, o, generator=g)
    leaves = [t.clone().requires_grad_() for t in (z, w2, b2)]
    cfg = SNNConfig()
    arms, results = {}, {}
    for name, lib in libs.items():
        ann_out = fused_layer.heads(*leaves, library=lib)
        snn_out = fused_layer.snn_layer(leaves[0], None, None, *leaves[1:], v, cfg, library=lib)[0]
        arms[f"ANN heads forward ({name})"] = lambda lib=lib: (fused_layer.heads(z, w2, b2, library=lib),)
        arms[f"SNN heads forward ({name})"] = lambda lib=lib: fused_layer.snn_layer(
            z, None, None, w2, b2, v, cfg, need_state=True, count=True, library=lib)
        for net, out in (("ANN", ann_out), ("SNN", snn_out)):
            arms[f"{net} heads backward ({name})"] = lambda out=out: torch.autograd.grad(
                out, leaves, grad, retain_graph=True)
        results[name] = tuple(t for arm in arms if arm.endswith(f"({name})") for t in arms[arm]())
    return arms, results


def membrane_arms(h: int, o: int) -> tuple[dict, dict]:
    """The SNN heads kernel on a membrane that is a slice of the state [B, H + O] (as a model
    stores it), read in place, against the same with the slice copied into rows of its own
    first (what fused_layer did before its kernels walked rows in memory order): a rollout
    step's forward and an update's forward + backward."""
    g = torch.Generator().manual_seed(h + o + 1)
    z = torch.randn(1, ROWS, h, generator=g)
    leaves = [z.clone().requires_grad_(), (torch.randn(1, h, o, generator=g) / h ** 0.5).requires_grad_(),
              (torch.randn(1, 1, o, generator=g) * 0.3).requires_grad_()]
    state = torch.randn(1, ROWS, h + o, generator=g)
    grad = torch.randn(1, ROWS, o, generator=g)
    cfg = SNNConfig()

    def step(membrane):
        def run():
            v = membrane()
            with torch.no_grad():
                rollout = fused_layer.snn_layer(z, None, None, *(t.detach() for t in leaves[1:]), v, cfg,
                                                need_state=True, count=True)
            out = fused_layer.snn_layer(leaves[0], None, None, *leaves[1:], v, cfg)[0]
            return (*rollout, out, *torch.autograd.grad(out, leaves, grad))
        return run

    arms = {"membrane slice in place": step(lambda: state[..., :h]),
            "membrane copied first": step(lambda: state[..., :h].contiguous())}
    results = {name: arm() for name, arm in arms.items()}
    return arms, results


def elu_arms(h: int, libs: dict[str, str | None]) -> tuple[dict, dict]:
    """A hidden layer's ELU, forward (in place on a fresh copy, as on a matmul's output) and
    backward, by each library and by ATen."""
    g = torch.Generator().manual_seed(h)
    z, grad = torch.randn(1, ROWS, h, generator=g) * 2, torch.randn(1, ROWS, h, generator=g)
    leaf = z.clone().requires_grad_()

    def run(elu):
        def call():
            out = elu(leaf * 1.0)
            return (out.detach(), *torch.autograd.grad(out, leaf, grad))
        return call

    arms, results = {}, {}
    for name, lib in libs.items():
        if lib is not None and not hasattr(ctypes.CDLL(lib), "fused_elu_forward"):
            continue  # a revision before the hidden ELU
        arms[f"ELU (kernel, {name})"] = run(lambda x, lib=lib: fused_layer.elu(x, library=lib))
        results[name] = arms[f"ELU (kernel, {name})"]()
    arms["ELU (ATen)"] = run(lambda x: torch.nn.functional.elu(x, inplace=True))
    return arms, results


def report(title: str, arms: dict, results: dict, reps: int, base: str) -> None:
    best = fastest(arms, reps)
    print(f"\n{title}")
    for k, t in best.items():
        print(f"  {k:34s} {t * 1e3:8.2f} ms")
    if "at rev" in results:
        same = all(torch.equal(a, b) for a, b in zip(results["this tree"], results["at rev"]))
        for k in best:
            if k.endswith("(this tree)"):
                rev = best[k.replace("(this tree)", "(at rev)")]
                print(f"ratio {title}, {k.replace(' (this tree)', '')}: at rev / this tree {rev / best[k]:.2f}x, "
                      f"{'the same bits' if same else 'OTHER BITS'}")
    if base in best:
        whole = best["whole layer (this tree)"]
        print(f"ratio {title}, whole layer over {base}: {best[base] / whole:.2f}x; over ATen: "
              f"{best['ATen'] / whole:.2f}x")
    if "ELU (ATen)" in best:
        print(f"ratio {title}, kernel over ATen: {best['ELU (ATen)'] / best['ELU (kernel, this tree)']:.2f}x")
    if "membrane copied first" in best:
        same = all(torch.equal(a, b) for a, b in zip(*results.values()))
        print(f"ratio SNN heads, membrane slice in place over copied first: "
              f"{best['membrane copied first'] / best['membrane slice in place']:.2f}x, "
              f"{'the same bits' if same else 'OTHER BITS'}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--against", metavar="REV", help="also time the kernel source of this git revision")
    ap.add_argument("--reps", type=int, default=25, help="interleaved calls per arm (the minimum is reported)")
    args = ap.parse_args()
    if not fused_layer.available():
        print("bench_fused_kernel: no C compiler builds runners/fused_layer.c here", file=sys.stderr)
        return 2
    set_threads(1)
    keep_freed_memory()  # as in a sweep's jobs: freed buffers are reused, not faulted in afresh
    print(machine_line(1))
    print(f"{ROWS} rows, one member, forward + backward unless named; min of {args.reps} interleaved calls; "
          f"MAX_INPUTS = {fused_layer.MAX_INPUTS}")
    with tempfile.TemporaryDirectory() as tmp:
        libs = {"this tree": None, **({"at rev": build_at(args.against, Path(tmp))} if args.against else {})}
        if args.against:
            print(f"at rev: runners/fused_layer.c of {args.against}")
        for d, h, o in LAYERS:
            arms, results = layer_arms(d, h, o, libs)
            report(f"layer: {d} inputs, width {h}, {o} outputs", arms, results, args.reps,
                   "ATen layer + heads kernel")
        for d, h, o in SNN_LAYERS:
            arms, results = snn_layer_arms(d, h, o, libs)
            report(f"SNN layer: {d} inputs, width {h}, {o} outputs", arms, results, args.reps, "")
        for h, o in HEADS:
            arms, results = heads_arms(h, o, libs)
            report(f"heads: width {h}, {o} outputs", arms, results, args.reps, "")
        arms, results = membrane_arms(256, 9)
        report("SNN heads: width 256, 9 outputs, a rollout step and an update step", arms, results, args.reps, "")
        for h in ELU_WIDTHS:
            arms, results = elu_arms(h, libs)
            report(f"hidden ELU: width {h}, forward + backward", arms, results, args.reps, "")
    return 0


if __name__ == "__main__":
    sys.exit(main())
