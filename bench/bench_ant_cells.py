"""What one PPO update of each Table 4 Ant cell costs on this CPU, against its floor.

For each cell of ``+experiment=ant_table4`` (ANN and SNN, width 256 at depths
1, 2 and 4) at the paper's 4096 envs x 16 rollouts, and for 1 and 2 threads
(torch and MuJoCo alike): CPU-seconds of this process per update, split into
rollout physics (inside ``env.step``), rollout network (the rest of the
rollout: policy, sampling, bookkeeping) and the update (GAE, 4 epochs x 2
minibatches); with the load average beside each row, since the machine may
be shared.

The floor of the same cell: the rollout's 65,536 env-steps at the env-steps
per CPU-second the bare physics reaches here (``mujoco.batch`` with zero
controls, measured in this run), plus the FLOPs of its network work (the
rollout's forward passes, 2 flops per weight per sample, and the update's
forward and backward, 6 per weight per sample per epoch) at the float32
matmul rate this machine reaches on one thread ([8192, 256] x [256, 256],
measured in this run). ``of floor`` is floor / measured: 100% would be no
overhead at all.

    python bench/bench_ant_cells.py [--updates 1] [--threads 1 2] [--cells ann:256 snn:256x256 ...]

A full 500-update run of a cell costs about 500 x its CPU-s per update plus
the evaluation; the table gives that as CPU-hours.
"""
from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch loads OpenMP
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import runners  # noqa: E402,F401  (pins the numerics before torch loads)
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from mujoco import batch  # noqa: E402

from runners.envs.ant import ASSET, AntParams  # noqa: E402
from runners.rl import build_agent  # noqa: E402
from runners.spec import RunSpec  # noqa: E402
from runners.tasks import make_env  # noqa: E402

CELLS = ["ann:256", "ann:256x256", "ann:256x256x256x256", "snn:256", "snn:256x256", "snn:256x256x256x256"]
ANT_PPO = {"envs": 4096, "rollouts": 16, "learning_epochs": 4, "mini_batches": 2, "grad_norm_clip": 0.0,
           "value_loss_scale": 1.0, "reward_scale": 0.01, "checkpoint_interval": 400, "write_interval": 40}


def load() -> float:
    return os.getloadavg()[0]


def matmul_rate(threads: int) -> float:
    """float32 FLOP per second of [8192, 256] x [256, 256] on ``threads`` threads (best of 5)."""
    torch.set_num_threads(threads)
    a, b = torch.randn(8192, 256), torch.randn(256, 256)
    best = float("inf")
    for _ in range(5):
        c0 = time.process_time()
        for _ in range(20):
            a @ b
        best = min(best, time.process_time() - c0)
    return 20 * 2 * 8192 * 256 * 256 / best


def physics_rate(envs: int, threads: int, steps: int = 8) -> float:
    """Env-steps per CPU-second of the bare Ant physics (its substeps per step, zero controls)."""
    p = AntParams()
    model = mujoco.MjModel.from_xml_path(ASSET)
    model.opt.timestep = p.dt / p.substeps  # as runners/envs/ant.py sets it
    sim = batch.Batch(model, nsim=envs, nthread=threads)
    sim.step(nstep=p.substeps)
    c0 = time.process_time()
    for _ in range(steps):
        sim.step(nstep=p.substeps)
    return envs * steps / (time.process_time() - c0)


def cell(net: str, topology: list[int], threads: int, updates: int) -> dict:
    torch.set_num_threads(threads)
    spec = RunSpec.from_dict({"task": "ant", "net": net, "topology": topology, "member_seeds": [0],
                              "threads": threads, "ppo": dict(ANT_PPO), "task_options": {"nthread": threads}})
    env = make_env("ant", [0], spec.ppo.envs, "cpu", nthread=threads)
    agent = build_agent(spec, env.obs_dim, env.act_dim, torch.device("cpu"))
    physics = [0.0]
    step = env.step

    def timed_step(actions):
        c0 = time.process_time()
        out = step(actions)
        physics[0] += time.process_time() - c0
        return out

    env.step = timed_step
    from runners.ppo import EpisodeTracker

    obs = env.reset()
    state = agent.model.initial_state(env.envs, agent.device)
    tracker = EpisodeTracker(torch.zeros(1, env.envs), torch.zeros(1, env.envs))
    rows = []
    for u in range(updates + 1):  # the first warms up (allocations, the fused LIF kernel's compile)
        physics[0] = 0.0
        c0, l0 = time.process_time(), load()
        roll, obs, state = agent.collect(env, obs, state, tracker)
        c1 = time.process_time()
        agent.update(roll, obs, state)
        c2 = time.process_time()
        tracker.flush()
        if u:
            rows.append({"physics": physics[0], "network": c1 - c0 - physics[0], "update": c2 - c1,
                         "load": (l0 + load()) / 2})
    out = {k: float(np.median([r[k] for r in rows])) for k in rows[0]}
    out["params"] = agent.model.n_params()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--updates", type=int, default=2, help="timed updates per cell (after one warm-up)")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--cells", nargs="+", default=CELLS, help="net:WxW... (default: the six Table 4 cells)")
    args = ap.parse_args()

    samples = ANT_PPO["envs"] * ANT_PPO["rollouts"]
    print(f"Ant cells at {ANT_PPO['envs']} envs x {ANT_PPO['rollouts']} rollouts, one member; "
          f"median of {args.updates} timed update(s) after a warm-up; CPU-seconds of this process.\n")
    print("| cell | threads | params | physics CPU-s | network CPU-s | update CPU-s | total CPU-s "
          "| floor CPU-s | of floor | 500 updates (CPU-h) | load |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    ratios = []
    # The floor counts CPU-seconds, so it takes each rate at its most efficient:
    # one thread (a second thread can halve the wall time, never the CPU cost).
    rate = matmul_rate(1)
    phys = {t: physics_rate(ANT_PPO["envs"], t) for t in args.threads}
    best_phys = max(phys.values())
    for threads in args.threads:
        for name in args.cells:
            net, topo = name.split(":")
            topology = [int(w) for w in topo.split("x")]
            m = cell(net, topology, threads, args.updates)
            total = m["physics"] + m["network"] + m["update"]
            flops = m["params"] * samples * (2 + 6 * ANT_PPO["learning_epochs"])
            floor = samples / best_phys + flops / rate
            ratios.append((name, threads, floor / total))
            print(f"| {net.upper()} [{topo.replace('x', ', ')}] | {threads} | {m['params']:,} | {m['physics']:.2f} "
                  f"| {m['network']:.2f} | {m['update']:.2f} | {total:.2f} | {floor:.2f} | {floor / total:.0%} "
                  f"| {500 * total / 3600:.2f} | {m['load']:.1f} |", flush=True)
    print("\nBare physics (mujoco.batch, zero controls): " + ", ".join(
        f"{phys[t]:,.0f} env-steps per CPU-second on {t} thread(s)" for t in args.threads)
        + f"; float32 matmul {rate / 1e9:.1f} GFLOP/s on one thread. The floor uses the best of each.\n")
    worst = min(ratios, key=lambda r: r[2])
    best = max(ratios, key=lambda r: r[2])
    print(f"ratio floor/measured: {best[2]:.2f} at best ({best[0]}, {best[1]} thread(s)), "
          f"{worst[2]:.2f} at worst ({worst[0]}, {worst[1]} thread(s))")


if __name__ == "__main__":
    main()
