"""Seed stacking: K seeds of Cartpole SNN [64] as one group vs the same K run
one after another in the same process. Prints transitions per second of both
and their ratio (expected >= 1.0 on this CPU, well above 5 on a GPU).

    python bench/bench_seed_stacking.py [--seeds 20] [--updates 20] [--device cpu] [--threads 2]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import machine_line, set_threads  # noqa: E402
from runners import PPOConfig, RunSpec, run_group  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--updates", type=int, default=20)
    ap.add_argument("--envs", type=int, default=512)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    set_threads(args.threads)
    print(machine_line(args.threads), f"device={args.device}")
    ppo = PPOConfig(envs=args.envs, updates=args.updates, eval=False)

    def spec(seeds):
        return RunSpec(task="cartpole", net="snn", topology=[64], member_seeds=seeds, device=args.device, ppo=ppo)

    run_group(spec([0]))  # warm-up (allocator, kernels)
    transitions = args.seeds * args.envs * ppo.rollouts * args.updates
    t0 = time.perf_counter()
    run_group(spec(list(range(args.seeds))))
    stacked = time.perf_counter() - t0
    t0 = time.perf_counter()
    for s in range(args.seeds):
        run_group(spec([s]))
    sequential = time.perf_counter() - t0
    print(f"| mode | seconds | transitions/s |\n|---|---|---|")
    print(f"| stacked K={args.seeds} | {stacked:.1f} | {transitions / stacked:,.0f} |")
    print(f"| sequential | {sequential:.1f} | {transitions / sequential:,.0f} |")
    print(f"ratio stacked/sequential: {sequential / stacked:.2f}x")


if __name__ == "__main__":
    main()
