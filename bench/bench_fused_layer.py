"""Does ``ppo.fused_layer`` (or another fast setting) change what the Cartpole cells learn, and what does a run cost?

The roofline (bench_roofline.py) times single updates. This script trains
whole runs at the paper's budget (conf/ppo/cartpole.yaml: 512 envs, 100
updates, 1 seed per run and 1 thread, as the grid's jobs), by default for
the wide single-hidden-layer cells the whole-layer kernel is for (``--cells``
takes deeper ones, which use its heads kernel):

- **Cost, against a peer in the same run**: the default kernels on the first
  ``--peer-seeds`` seeds, the fused layer on the same seeds; train seconds
  (CPU) per run and the ratio.
- **Learning**: the fused runs' final evaluation returns beside the committed
  grid's default runs of the same seeds (results/cartpole_grid/ledger.sqlite)
  and beside the grid's median over every seed of the cell. The fused layer
  does not give ATen's bits, so a run's trajectory differs from the default's
  from its first update on, as a run on another machine does (REPRODUCTION.md,
  "Do the grid's numbers repeat on another machine?"); what should hold is
  the distribution over seeds, which a handful of seeds can only check
  coarsely (a median far outside the grid's quartiles would be a finding).

``--settings`` names the fast arm's ppo settings (default
``fused_layer=true``; e.g. ``fused_layer=true fused_loss=true`` for the
small cells, where the loss's ops are the cost).

    python bench/bench_fused_layer.py [--cells ann:2048 snn:2048] [--seeds 3] [--peer-seeds 1]
                                      [--settings fused_layer=true fused_loss=true]
"""
from __future__ import annotations

import argparse
import os
import sqlite3
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import machine_line, ppo_overrides, set_threads  # noqa: E402
from runners import PPOConfig, RunSpec, fused_layer, run_group  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
LEDGER = ROOT / "results" / "cartpole_grid" / "ledger.sqlite"


def ledger_returns(cell: str) -> dict[int, float]:
    """Seed -> final evaluation return of the committed grid's finished runs of ``cell`` (e.g. ann:2048)."""
    net, topo = cell.split(":")
    con = sqlite3.connect(f"file:{LEDGER}?mode=ro", uri=True)
    try:
        rows = con.execute("SELECT seed, eval_return FROM runs WHERE status = 'ok' AND run_id LIKE ?",
                           (f"cartpole.{net}.{topo}.s%",)).fetchall()
    finally:
        con.close()
    return {int(s): float(r) for s, r in rows}


def train(cell: str, seed: int, settings: dict) -> tuple[float, float]:
    """(final evaluation return, CPU seconds of training) of one full-budget run with ppo ``settings``."""
    net, topo = cell.split(":")
    spec = RunSpec(task="cartpole", net=net, topology=[int(w) for w in topo.split("x")], member_seeds=[seed],
                   ppo=PPOConfig(**settings))
    t0 = time.process_time()
    rec = run_group(spec)[0]
    return rec["eval_return"], time.process_time() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", nargs="+", default=["ann:2048", "snn:2048"])
    ap.add_argument("--seeds", type=int, default=3, help="fused runs per cell, seeds 0..N-1")
    ap.add_argument("--peer-seeds", type=int, default=1, help="default-kernel runs per cell in this run (the cost peer)")
    ap.add_argument("--settings", nargs="+", default=["fused_layer=true"], metavar="KEY=VALUE",
                    help="the fast arm's ppo settings (runners/spec.py PPOConfig)")
    args = ap.parse_args()
    fast = ppo_overrides(ap, args.settings, "--settings")
    set_threads(1)
    print(machine_line(1))
    print(f"fast arm: {fast}")
    if fast.get("fused_layer") and not fused_layer.available():
        print("the fused kernel does not build here (no C compiler): nothing to measure")
        return 1
    print("\n| cell | seed | kernels | final eval return | committed grid, same seed (default) | CPU s per run | load |")
    print("|---|---:|---|---:|---:|---:|---:|")
    summary = []
    for cell in args.cells:
        grid = ledger_returns(cell)
        times = {True: [], False: []}
        fused_returns = []
        for seed in range(args.seeds):
            for fused in ([False, True] if seed < args.peer_seeds else [True]):
                ret, cpu = train(cell, seed, fast if fused else {})
                times[fused].append(cpu)
                if fused:
                    fused_returns.append(ret)
                print(f"| {cell} | {seed} | {'fused' if fused else 'default'} | {ret:.1f} | "
                      f"{grid.get(seed, float('nan')):.1f} | {cpu:.1f} | {os.getloadavg()[0]:.1f} |",
                      flush=True)
        same = [grid[s] for s in range(args.seeds) if s in grid]
        quart = statistics.quantiles(grid.values(), n=4) if len(grid) >= 4 else [float("nan")] * 3
        summary.append(
            f"ratio default/fused CPU s per run, {cell}: "
            f"{statistics.median(times[False]) / statistics.median(times[True][:len(times[False])]):.2f}x "
            f"(seeds 0-{args.peer_seeds - 1}, same run)")
        summary.append(
            f"learning {cell}: fused median {statistics.median(fused_returns):.1f} over seeds 0-{args.seeds - 1}; "
            f"the grid's default runs of those seeds {statistics.median(same):.1f}; the grid's {len(grid)} seeds: "
            f"quartiles {quart[0]:.1f}, {quart[1]:.1f}, {quart[2]:.1f}")
    print()
    for line in summary:
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
