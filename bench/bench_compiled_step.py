"""A whole PPO optimizer step as one compiled graph, against eager autograd + Adam, for small Cartpole nets.

The roofline (bench_roofline.py) finds the small Cartpole cells dispatch-bound:
about 1,400 ops per update with the fused settings, each paying autograd's and
Python's bookkeeping. This measures what removing that would gain, on the step
itself: a one-layer ANN of the Cartpole cell's shapes (a minibatch of 8192
samples, 4 observations, 1 action's mean and the value; the update's 8 epochs
of one minibatch each, conf/ppo/cartpole.yaml), its clipped PPO loss with the
clipped value loss (scale 2), the gradient-norm clip and Adam:

- **eager**: autograd's backward, ``torch.nn.utils.clip_grad_norm_`` and
  ``torch.optim.Adam``, the way a PPO step is usually written;
- **compiled**: the same step as one function (the gradient through
  ``torch.func.grad_and_value``, the clip and Adam's update written out as
  torch.optim.Adam computes it), under ``torch.compile(fullgraph=True)``.

Both start from the same weights and take the same 8 steps; the script checks
that they end within float32 rounding of each other (it stops if not), then
prints CPU ms per update (8 steps, best of ``--reps``, the two arms interleaved), and the compile's CPU
seconds in a fresh process, first with an empty inductor cache (cold) and
again with the cache that run left (warm), with the updates after which the
compile pays for itself. This is the standalone step, not runners/ppo.py's
update (which also scales observations and values, computes GAE and tracks
the KL-adaptive rate): the ratio is what compiling the step would gain there.

    python bench/bench_compiled_step.py [--widths 8 64] [--reps 5]
"""
from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import torch  # noqa: E402
import torch.nn.functional as F  # noqa: E402
from torch.func import grad_and_value  # noqa: E402

from bench.common import fastest, machine_line, set_threads  # noqa: E402

SAMPLES, OBS, STEPS = 8192, 4, 8
LR, BETAS, EPS, MAX_NORM = 3e-4, (0.9, 0.999), 1e-8, 1.0
RATIO_CLIP, VALUE_CLIP, VALUE_SCALE = 0.2, 0.2, 2.0


def init(width: int) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    return {"w1": torch.randn(OBS, width, generator=g) / math.sqrt(OBS), "b1": torch.zeros(width),
            "wm": torch.randn(width, 1, generator=g) * 0.01, "bm": torch.zeros(1),
            "wv": torch.randn(width, 1, generator=g) / math.sqrt(width), "bv": torch.zeros(1),
            "log_std": torch.zeros(1)}


def minibatch() -> tuple[torch.Tensor, ...]:
    """obs [B, 4], actions [B, 1], old log-probs, advantages, returns, old values [B]."""
    g = torch.Generator().manual_seed(1)
    obs, act = torch.randn(SAMPLES, OBS, generator=g), torch.randn(SAMPLES, 1, generator=g)
    old_lp = -0.92 - 0.5 * act.squeeze(-1) ** 2
    adv, ret, val = (torch.randn(SAMPLES, generator=g) for _ in range(3))
    return obs, act, old_lp, adv, ret, val


def loss_fn(p, obs, act, old_lp, adv, ret, val) -> torch.Tensor:
    h = F.elu(obs @ p["w1"] + p["b1"])
    mean, value = h @ p["wm"] + p["bm"], (h @ p["wv"] + p["bv"]).squeeze(-1)
    ls = p["log_std"]
    logp = (-0.5 * ((act - mean) / ls.exp()) ** 2 - ls - 0.5 * math.log(2 * math.pi)).sum(-1)
    ratio = (logp - old_lp).exp()
    policy = -torch.min(adv * ratio, adv * ratio.clamp(1 - RATIO_CLIP, 1 + RATIO_CLIP)).mean()
    pred = val + (value - val).clamp(-VALUE_CLIP, VALUE_CLIP)
    return policy + VALUE_SCALE * ((ret - pred) ** 2).mean()


def functional_step(p, m, v, t, data):
    """One step: the loss's gradient, clipped to MAX_NORM, then Adam as torch.optim.Adam computes it."""
    grads, loss = grad_and_value(loss_fn)(p, *data)
    norm = torch.linalg.vector_norm(torch.stack([torch.linalg.vector_norm(g) for g in grads.values()]))
    coef = torch.clamp(MAX_NORM / (norm + 1e-6), max=1.0)
    t = t + 1
    b1, b2 = BETAS
    bc1, bc2 = 1 - b1 ** t, 1 - b2 ** t
    new_p, new_m, new_v = {}, {}, {}
    for k in p:
        g = grads[k] * coef
        new_m[k] = m[k].lerp(g, 1 - b1)
        new_v[k] = v[k] * b2 + (1 - b2) * g * g
        denom = new_v[k].sqrt() / bc2.sqrt() + EPS
        new_p[k] = p[k] - (LR / bc1) * new_m[k] / denom
    return new_p, new_m, new_v, t, loss


def run_functional(step, width: int, data) -> dict[str, torch.Tensor]:
    p = init(width)
    m, v = ({k: torch.zeros_like(x) for k, x in p.items()} for _ in range(2))
    t = torch.zeros(())
    for _ in range(STEPS):
        p, m, v, t, _ = step(p, m, v, t, data)
    return p


def run_eager(width: int, data) -> dict[str, torch.Tensor]:
    p = {k: x.requires_grad_() for k, x in init(width).items()}
    opt = torch.optim.Adam(p.values(), lr=LR, betas=BETAS, eps=EPS)
    for _ in range(STEPS):
        opt.zero_grad()
        loss_fn(p, *data).backward()
        torch.nn.utils.clip_grad_norm_(p.values(), MAX_NORM)
        opt.step()
    return {k: x.detach() for k, x in p.items()}


def child(width: int) -> None:
    """In a fresh process: CPU-seconds of the compile and first update, as JSON."""
    set_threads(1)
    data = minibatch()
    c0 = time.process_time()
    run_functional(torch.compile(functional_step, fullgraph=True, dynamic=False), width, data)
    print(json.dumps({"first_update_s": time.process_time() - c0}))


def compile_seconds(width: int, cache: str) -> float:
    env = {**os.environ, "TORCHINDUCTOR_CACHE_DIR": cache}
    out = subprocess.run([sys.executable, __file__, "--child", str(width)], env=env, check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])["first_update_s"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--widths", type=int, nargs="+", default=[8, 64], help="hidden widths (one layer), >= 1")
    ap.add_argument("--reps", type=int, default=5, help="timed updates per arm, >= 1")
    ap.add_argument("--child", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.child)
        return 0
    if min(args.widths) < 1 or args.reps < 1:
        ap.exit(2, f"--widths: each >= 1 (got {args.widths}); --reps: >= 1 (got {args.reps})\n")
    set_threads(1)
    print(machine_line(1))
    print(f"one-layer ANN, {SAMPLES} samples x {OBS} observations, 1 action + value; {STEPS} optimizer steps per "
          f"update (Cartpole's epochs x minibatches); CPU ms per update, best of {args.reps}; compile: CPU-s of a "
          f"fresh process's compile + first update, with an empty inductor cache (cold) and again with it (warm)\n")
    print("| cell | eager ms/update | compiled ms/update | x | compile cold s | compile warm s | "
          "updates to pay for a warm compile | load |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    data = minibatch()
    compiled = torch.compile(functional_step, fullgraph=True, dynamic=False)
    lines = []
    for width in args.widths:
        ours, theirs = run_functional(compiled, width, data), run_eager(width, data)
        worst = max(((ours[k] - theirs[k]).abs().max() / theirs[k].abs().max().clamp(min=1e-12)).item() for k in ours)
        if worst > 1e-4:
            print(f"check failed: ANN [{width}] compiled and eager steps differ by {worst:.2e} of the weights' scale")
            return 1
        best = fastest({"eager": lambda: run_eager(width, data),
                        "compiled": lambda: run_functional(compiled, width, data)}, args.reps)
        eager, comp = 1e3 * best["eager"], 1e3 * best["compiled"]
        with tempfile.TemporaryDirectory() as cache:
            cold, warm = compile_seconds(width, cache), compile_seconds(width, cache)
        saved = (eager - comp) / 1e3
        pays = f"{warm / saved:,.0f}" if saved > 0 else "never"
        print(f"| cartpole ANN [{width}] | {eager:.1f} | {comp:.1f} | {eager / comp:.2f}x | {cold:.1f} | {warm:.1f} | "
              f"{pays} | {os.getloadavg()[0]:.1f} |", flush=True)
        lines.append(f"ratio compiled step over eager autograd + Adam, cartpole ANN [{width}]: {eager / comp:.2f}x "
                     f"per update ({comp:.1f} vs {eager:.1f} ms; weights within {worst:.1e} of each other after "
                     f"{STEPS} steps); a warm compile ({warm:.1f} CPU-s) pays for itself after {pays} updates")
    print("\n" + "\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
