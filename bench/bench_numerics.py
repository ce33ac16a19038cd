"""What pinned numerics cost: time per PPO update, pinned against native, in one run.

Pinned mode (runners/numerics.py) fixes ATen's, MKL's, oneDNN's and
inductor's code paths to an AVX2 baseline; native lets each library take the
widest path this machine has. Both are read when a process starts, so each
mode trains in processes of its own: rounds of (pinned, native) processes,
interleaved so that a drifting load hits both alike, each timing every cell
(median seconds per update after a warm-up update); each cell keeps its
fastest round per mode. Cells: a small and a large Cartpole ANN and a
Cartpole SNN (the fused LIF kernel), at the paper's Cartpole batch (512 envs
x 16 rollouts, 8 epochs), one thread.

    python bench/bench_numerics.py [--updates 3] [--rounds 2]

On a machine whose best path is AVX2 the two modes take the same kernels
(ratio ~1); on an AVX-512 machine the ratio is what the portability costs.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
CELLS = [("ann", [8]), ("ann", [1024, 1024]), ("snn", [256])]

CHILD = """
import json, sys, time
import runners
import torch
from runners import numerics
from runners.rl import build_agent
from runners.ppo import EpisodeTracker
from runners.spec import RunSpec
from runners.tasks import make_env
torch.set_num_threads(1)
updates = int(sys.argv[1])
out = {"mode": numerics.describe()["numerics"], "isa": numerics.describe()["isa"], "cells": []}
for net, topology in json.loads(sys.argv[2]):
    spec = RunSpec.from_dict({"task": "cartpole", "net": net, "topology": topology, "member_seeds": [0],
                              "threads": 1, "ppo": {"envs": 512}})
    env = make_env("cartpole", [0], 512, "cpu")
    agent = build_agent(spec, env.obs_dim, env.act_dim, torch.device("cpu"))
    obs, state = env.reset(), agent.model.initial_state(512, agent.device)
    tracker = EpisodeTracker(torch.zeros(1, 512), torch.zeros(1, 512))
    times = []
    for u in range(updates + 1):
        t0 = time.perf_counter()
        roll, obs, state = agent.collect(env, obs, state, tracker)
        agent.update(roll, obs, state)
        tracker.flush()
        if u:
            times.append(time.perf_counter() - t0)
    out["cells"].append(sorted(times)[len(times) // 2])
print(json.dumps(out))
"""


def child(mode: str, updates: int) -> dict:
    env = {**os.environ, "SWEEP_NUMERICS": mode, "PYTHONPATH": ROOT, "OMP_WAIT_POLICY": "PASSIVE"}
    for key in ("ATEN_CPU_CAPABILITY", "MKL_CBWR", "ONEDNN_MAX_CPU_ISA"):
        env.pop(key, None)  # native: the libraries' own choice
    done = subprocess.run([sys.executable, "-c", CHILD, str(updates), json.dumps(CELLS)], env=env,
                          capture_output=True, text=True, timeout=3600)
    if done.returncode:
        raise SystemExit(done.stderr[-2000:])
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--updates", type=int, default=3, help="timed updates per cell (after one warm-up)")
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()
    best: dict[str, list[float]] = {}
    isa = {}
    load = [os.getloadavg()[0]]
    for _ in range(args.rounds):
        for mode in ("pinned", "native"):
            got = child(mode, args.updates)
            isa[mode] = got["isa"]
            best[mode] = [min(a, b) for a, b in zip(best.get(mode, got["cells"]), got["cells"])]
    load.append(os.getloadavg()[0])
    print(f"Seconds per PPO update, Cartpole, 512 envs x 16 rollouts, one thread; fastest of {args.rounds} "
          f"rounds, each the median of {args.updates} updates. ATen path: pinned {isa['pinned']}, "
          f"native {isa['native']}; load {load[0]:.1f} -> {load[1]:.1f}.\n")
    print("| cell | pinned s/update | native s/update | pinned / native |")
    print("|---|---:|---:|---:|")
    ratios = []
    for (net, topology), p, n in zip(CELLS, best["pinned"], best["native"]):
        ratios.append(p / n)
        print(f"| {net.upper()} {topology} | {p:.3f} | {n:.3f} | {p / n:.2f} |")
    print(f"\nratio pinned/native time per update: {min(ratios):.2f}-{max(ratios):.2f} "
          "(above 1.10 would be a cost worth naming)")


if __name__ == "__main__":
    main()
