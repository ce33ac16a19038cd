"""Every cell of the Cartpole grid and the Ant cells against this machine's floor, per PPO update.

For each cell (conf/grid/paper.yaml's 30 topologies x ANN/SNN at
conf/ppo/cartpole.yaml's settings, and bench_ant_cells.py's six Table 4 cells
at conf/ppo/ant.yaml's), one member, one thread:

- **FLOPs per update**, counted from the layer sizes: every weight costs 2
  FLOPs per sample forward (the rollout's T x N steps, the update's
  last-value pass and its epochs x T x N samples), 2 more for its gradient
  and 2 for the gradient of its input (except the first layer's, whose input
  is the observation). ``torch.utils.flop_counter`` counts one real update of
  two cells; the script prints both counts and stops if they differ.
- **Measured** CPU-seconds per update of this process, split into the
  environment (inside ``env.step``), the rest of the rollout (policy,
  sampling, bookkeeping) and the update (GAE, epochs x minibatches), the
  median of ``--updates`` after one warm-up.
- **The floor**: the FLOPs at the best float32 matmul rate one thread reaches
  here (measured in this run), plus the environment's necessary work
  (Cartpole: the env-steps at the rate of its ``env.step`` with zero actions;
  the Ant: the CPU-seconds of the ``mujoco.batch`` physics steps inside the
  measured update's own ``env.step`` calls, on the states its policy visits,
  since physics cost follows the contacts, which a policy changes (0.7-1.2x
  of the zero-control figure for the same steps, printed beside it), plus the
  torch ops the update dispatches outside the environment
  (counted in this run with a dispatch mode) at the irreducible cost of one
  op (a 1-element in-place add, measured in this run).
- **measured / floor**, against the goal (every Cartpole cell within 1.5x, the
  Ant update within 1.3x, on an idle machine), and the grid's total: the
  committed ledger's real run times (results/cartpole_grid/ledger.sqlite,
  ``train_seconds``, the median and the best run of each cell, x 20 seeds)
  against the sum of the floors (goal 1.3x).
- **Peers in the same run**, on the measured cells: ``ppo.reordered_head_grad``
  (the heads' weight gradient as (g^T x)^T), ``ppo.compiled_elu`` (ANN cells)
  and ``ppo.fused_layer`` (the last hidden activation and the heads as one C
  kernel, runners/fused_layer.py: the whole layer for one-layer nets on few
  inputs), and that with ``ppo.fused_loss`` (the PPO loss as one autograd
  node, runners/ppo_loss.py: fewer ops per optimizer step), with each peer's
  measured/floor.
- **The activation bound**: what the floor leaves out and no kernel can
  skip, the hidden activations of every forward pass (the rollout, the
  last-value pass, each epoch): the ANN's ELU at the fused kernel's own
  ``exp`` (cache-resident, so its arithmetic alone), the SNN's membrane read
  and written at a rollout step and read at each epoch, at this thread's
  streaming rates; all measured in this run. (floor + term) / floor is the
  lowest measured/floor a kernel computing the activation to float
  accuracy can reach, per cell and for the grid.
- **The allocator.** Every column keeps freed memory, as a sweep's job does
  (``executor.keep_freed_memory``, runners/memory.py), so "measured" is what a
  sweep gets. With ``SWEEP_KEEP_FREED_MEMORY=0`` the columns use glibc's
  default allocator instead (every large tensor page-faulted in afresh), and
  kept memory is measured last as a peer, since it cannot be undone in the
  process.

Timings on shared cores are inflated by what else runs (the load is printed
beside every row); the ratios within one run are the point. The ledger's run
times are wall seconds beside another worker.

    python bench/bench_roofline.py [--quick] [--updates 1] [--cells cartpole:ann:2048 ant:snn:256 ...]
                                   [--ppo KEY=VALUE ...] [--no-peers] [--ledger PATH]

``--quick`` measures a representative subset (a small ANN, a mid SNN, a
FLOP-bound deep ANN and the widest Cartpole cells; the Ant's one-layer ANN
and SNN and its two-layer ANN)
in a few minutes on an idle machine; the floors and the ledger comparison
still cover every Cartpole cell.
"""
from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch loads OpenMP
os.environ.setdefault("SWEEP_KEEP_FREED_MEMORY", "1")  # as in a sweep's jobs; read when runners is imported

import argparse  # noqa: E402
import sqlite3  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import runners  # noqa: E402,F401  (pins the numerics before torch loads)
import torch  # noqa: E402
import yaml  # noqa: E402
from torch.utils.flop_counter import FlopCounterMode  # noqa: E402

from bench.bench_ant_cells import CELLS as ANT_CELLS, matmul_rate, physics_rate  # noqa: E402
from bench.common import machine_line, op_counter, ppo_overrides, set_threads  # noqa: E402
from runners import fused_layer, lif_kernel  # noqa: E402
from runners.memory import KEEP_ENV, keep_freed_memory  # noqa: E402
from runners.ppo import EpisodeTracker  # noqa: E402
from runners.rl import build_agent  # noqa: E402
from runners.spec import RunSpec  # noqa: E402
from runners.tasks import make_env  # noqa: E402

LEDGER = ROOT / "results" / "cartpole_grid" / "ledger.sqlite"
SEEDS_PER_CELL = 20
GOAL_CELL, GOAL_GRID, GOAL_ANT = 1.5, 1.3, 1.3
OBS_ACT = {"cartpole": (4, 1), "ant": (60, 8)}
QUICK_CELLS = ["cartpole:ann:8", "cartpole:snn:64x64", "cartpole:ann:256x256x256x256", "cartpole:ann:2048",
               "cartpole:snn:2048", "ant:ann:256", "ant:snn:256", "ant:ann:256x256"]
FLOP_CHECK = ["cartpole:ann:64x64", "cartpole:snn:16"]
OP_WIDTH = 128
"""Op counts do not depend on the width once every fused-LIF threshold is
crossed (runners/lif_kernel.MIN_ELEMENTS: update from width 8, rollout from
128); wider cells not measured take the count of their net and depth here."""


def ppo_settings(task: str) -> dict:
    return yaml.safe_load((ROOT / "conf" / "ppo" / f"{task}.yaml").read_text())


def grid_cells() -> list[str]:
    grid = yaml.safe_load((ROOT / "conf" / "grid" / "paper.yaml").read_text())
    return [f"cartpole:{net}:{'x'.join(map(str, t))}" for t in grid["topologies"] for net in grid["nets"]]


def parse(cell: str) -> tuple[str, str, list[int]]:
    task, net, topo = cell.split(":")
    return task, net, [int(w) for w in topo.split("x")]


def label(cell: str) -> str:
    task, net, topo = parse(cell)
    return f"{task} {net.upper()} [{', '.join(map(str, topo))}]"


def flops(task: str, topology: list[int], ppo: dict) -> dict[str, float]:
    """Matmul FLOPs of one update (one member): rollout and update (incl. its last-value pass)."""
    obs, act = OBS_ACT[task]
    sizes = [obs, *topology]
    weights = sum(a * b for a, b in zip(sizes[:-1], sizes[1:])) + topology[-1] * (act + 1)
    first = obs * topology[0]
    samples = ppo["rollouts"] * ppo["envs"]
    per_sample_train = 2 * weights + 2 * weights + 2 * (weights - first)
    return {"rollout": 2 * weights * samples,
            "update": 2 * weights * ppo["envs"] + ppo["learning_epochs"] * samples * per_sample_train}


def activations(topology: list[int], ppo: dict) -> dict[str, float]:
    """Hidden units one update evaluates (one member): every forward pass's
    sum of widths per sample, the rollout's T x N steps with the update's
    last-value pass (N), and the update's epochs x T x N samples."""
    samples, units = ppo["rollouts"] * ppo["envs"], sum(topology)
    return {"rollout": (samples + ppo["envs"]) * units, "update": ppo["learning_epochs"] * samples * units}


def elu_cost(repeats: int = 7, rows: int = 64, width: int = 1024) -> float:
    """Seconds per element of the fused kernel's ELU forward (runners/fused_layer.c's own exp), on a
    cache-resident [rows, width] block, best of ``repeats``: what computing it costs, without memory."""
    x = torch.randn(rows, width)
    calls = max(1, 2_000_000 // x.numel())
    best = float("inf")
    for _ in range(repeats):
        c0 = time.process_time()
        for _ in range(calls):
            fused_layer.elu(x)  # in place: after the first call x >= -1, and every lane takes the exp anyway
        best = min(best, (time.process_time() - c0) / calls)
    return best / x.numel()


def stream_rates(elements: int = 16 << 20, repeats: int = 9) -> tuple[float, float]:
    """Bytes per CPU-second one thread streams here: (read + write, as a copy; read only, as a sum), best of ``repeats``."""
    x, y = torch.randn(elements), torch.empty(elements)
    copy = read = float("inf")
    for _ in range(repeats):
        c0 = time.process_time()
        y.copy_(x)
        c1 = time.process_time()
        x.sum()
        c2 = time.process_time()
        copy, read = min(copy, c1 - c0), min(read, c2 - c1)
    return 8 * elements / copy, 4 * elements / read


def spec_of(cell: str, ppo_extra: dict | None = None, snn: dict | None = None) -> RunSpec:
    task, net, topology = parse(cell)
    ppo = {**ppo_settings(task), **(ppo_extra or {})}
    options = {"nthread": 1} if task == "ant" else {}
    return RunSpec.from_dict({"task": task, "net": net, "topology": topology, "member_seeds": [0], "threads": 1,
                              "ppo": ppo, "snn": snn or {}, "task_options": options})


class Job:
    """One cell's env and agent, with ``env.step`` timed (and op-counted apart)."""

    def __init__(self, cell: str, ppo_extra: dict | None = None, snn: dict | None = None):
        spec = spec_of(cell, ppo_extra, snn)
        self.env = make_env(spec.task, spec.member_seeds, spec.ppo.envs, "cpu", **spec.task_options)
        self.agent = build_agent(spec, self.env.obs_dim, self.env.act_dim, torch.device("cpu"))
        self.env_cpu, self.counter = 0.0, None
        step = self.env.step

        def timed_step(actions):
            c0 = time.process_time()
            ops = self.counter.ops if self.counter is not None else 0
            out = step(actions)
            if self.counter is not None:
                self.counter.ops = ops  # the environment's ops are in its own rate, not the op floor
            self.env_cpu += time.process_time() - c0
            return out

        self.env.step = timed_step
        self.physics_cpu = 0.0
        sim = getattr(self.env, "sim", None)
        if sim is not None and hasattr(sim, "batch"):  # a MuJoCo CPU backend: its physics, timed apart
            sim_step = sim.step

            def timed_physics(ctrl):
                c0 = time.process_time()
                sim_step(ctrl)
                self.physics_cpu += time.process_time() - c0

            sim.step = timed_physics
        self.obs = self.env.reset()
        self.state = self.agent.model.initial_state(self.env.envs, "cpu")
        k = len(spec.member_seeds)
        self.tracker = EpisodeTracker(torch.zeros(k, self.env.envs), torch.zeros(k, self.env.envs))

    def update(self) -> dict[str, float]:
        """One rollout and update: CPU-seconds of env (of which physics: the
        MuJoCo steps, 0 for Cartpole), rollout (rest) and update; wall seconds."""
        self.env_cpu = self.physics_cpu = 0.0
        w0, c0 = time.perf_counter(), time.process_time()
        roll, self.obs, self.state = self.agent.collect(self.env, self.obs, self.state, self.tracker)
        c1 = time.process_time()
        self.agent.update(roll, self.obs, self.state)
        c2 = time.process_time()
        self.tracker.flush()
        return {"env": self.env_cpu, "physics": self.physics_cpu, "rollout": c1 - c0 - self.env_cpu,
                "update": c2 - c1, "wall": time.perf_counter() - w0}


def measure(cell: str, updates: int, ppo_extra: dict | None = None) -> dict[str, float]:
    return measure_side_by_side(cell, updates, [ppo_extra])[0]


def measure_side_by_side(cell: str, updates: int, variants: list[dict | None]) -> list[dict[str, float]]:
    """Each variant's medians (CPU-s of env, rollout, update; total; mean load)
    over ``updates`` timed updates after a warm-up, the variants' updates taken
    in turn, so that a change of load in the run falls on all of them alike."""
    jobs = [Job(cell, extra) for extra in variants]
    for job in jobs:
        job.update()  # warm-up: allocations, compiled kernels
    rows, loads = [[] for _ in jobs], [[] for _ in jobs]
    for _ in range(updates):
        for job, r, load in zip(jobs, rows, loads):
            load.append(os.getloadavg()[0])
            r.append(job.update())
    outs = []
    for r, load in zip(rows, loads):
        out = {k: statistics.median(x[k] for x in r) for k in r[0]}
        out["total"] = out["env"] + out["rollout"] + out["update"]
        out["load"] = statistics.mean(load)
        outs.append(out)
    return outs


UNFUSED = {"fused": False}
"""A dispatch mode cannot see into a compiled kernel (torch.compile skips under
one), so ops and FLOPs are counted on the unfused LIF: the same matmuls, and
about 10 more elementwise ops per spiking tick than the fused path dispatches
(an op floor higher by about 1 ms per update at most)."""


def count_ops(cell: str) -> int:
    """ATen ops of one rollout + update outside the environment (after a warm-up update)."""
    job = Job(cell, snn=UNFUSED)
    job.update()
    job.counter = op_counter()
    with job.counter:
        job.update()
    return job.counter.ops


def counted_flops(cell: str) -> float:
    """What torch.utils.flop_counter counts over one rollout + update of ``cell``."""
    job = Job(cell, snn=UNFUSED)
    with FlopCounterMode(display=False) as fc:
        job.update()
    return float(fc.get_total_flops())


def op_cost(repeats: int = 7, n: int = 2000) -> float:
    """Seconds of one dispatched op that does (almost) nothing: 1-element in-place add, best of ``repeats``."""
    a, b = torch.zeros(1), torch.ones(1)
    best = float("inf")
    for _ in range(repeats):
        c0 = time.process_time()
        for _ in range(n):
            a.add_(b)
        best = min(best, (time.process_time() - c0) / n)
    return best


def cartpole_env_rate(envs: int, steps: int = 200) -> float:
    """Env-steps per CPU-second of the bare Cartpole (``env.step``, zero actions), best of 3."""
    env = make_env("cartpole", [0], envs, "cpu")
    env.reset()
    zero = torch.zeros(1, envs, 1)
    best = float("inf")
    for _ in range(3):
        c0 = time.process_time()
        for _ in range(steps):
            env.step(zero)
        best = min(best, time.process_time() - c0)
    return envs * steps / best


def ledger_times(path: Path) -> dict[str, tuple[float, float, int]]:
    """Per Cartpole cell: (median, best) train seconds of its finished runs, and how many."""
    out: dict[str, list[float]] = {}
    with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as db:
        for net, topo, secs in db.execute("SELECT net, topology, train_seconds FROM runs "
                                          "WHERE task = 'cartpole' AND status = 'ok' AND train_seconds > 0"):
            widths = yaml.safe_load(topo)
            out.setdefault(f"cartpole:{net}:{'x'.join(map(str, widths))}", []).append(secs)
    return {c: (statistics.median(v), min(v), len(v)) for c, v in out.items()}


def op_rep(cell: str) -> str:
    """The cell whose op count stands for ``cell`` when it is not counted itself."""
    task, net, topo = parse(cell)
    if net == "ann":
        width = 2
    else:
        width = 2 if topo[0] < 8 else 8 if topo[0] < OP_WIDTH else OP_WIDTH
    return f"{task}:{net}:{'x'.join([str(width)] * len(topo))}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="measure the representative subset QUICK_CELLS")
    ap.add_argument("--updates", type=int, default=1, help="timed updates per cell, after one warm-up")
    ap.add_argument("--cells", nargs="+", default=None, help="task:net:WxW... (default: every grid and Ant cell)")
    ap.add_argument("--no-peers", action="store_true", help="skip the settings and allocator peers")
    ap.add_argument("--no-memory-peer", action="store_true", help="skip the allocator peer only")
    ap.add_argument("--ppo", nargs="+", default=[], metavar="KEY=VALUE",
                    help="ppo settings for every measured column, e.g. reordered_head_grad=true compiled_elu=true")
    ap.add_argument("--ledger", default=str(LEDGER))
    ap.add_argument("--matmul-gflops", type=float, default=0,
                    help="the matmul rate of the floor (default: measured in this run, which a loaded machine lowers)")
    args = ap.parse_args()
    for cell in args.cells or []:
        try:
            task, net, topo = parse(cell)
            ok = task in OBS_ACT and net in ("ann", "snn") and min(topo) >= 1
        except ValueError:
            ok = False
        if not ok:
            ap.exit(2, f"--cells: '{cell}'; allowed: TASK:NET:WxW... with TASK cartpole|ant, NET ann|snn, "
                       "widths >= 1 (e.g. cartpole:ann:64x64)\n")
    base = ppo_overrides(ap, args.ppo, "--ppo")
    set_threads(1)
    # Decided once per process: ask before any dispatch mode, under which it would fail.
    fused_lif = lif_kernel.available("cpu")
    all_cart = grid_cells()
    measured_cells = args.cells or (QUICK_CELLS if args.quick else all_cart + [f"ant:{c}" for c in ANT_CELLS])
    print(machine_line(1), f"OMP_WAIT_POLICY={os.environ.get('OMP_WAIT_POLICY')}")
    if os.environ.get(KEEP_ENV) == "1":  # applied when runners was imported; cannot be undone
        print(f"{KEEP_ENV}=1: freed memory kept from the start, as in a sweep's jobs, so every column measures "
              f"that; {KEEP_ENV}=0 measures glibc's default allocator, with kept memory as a peer")
        args.no_memory_peer = True
    if base:
        print(f"ppo settings of every measured column: {base}")
    print(f"mode: {'quick (representative subset measured)' if args.quick else 'cells given' if args.cells else 'full'}; "
          f"{args.updates} timed update(s) per cell after a warm-up; CPU-seconds of this process, 1 thread\n")

    # Rates of this run (best of several: what one thread reaches here at this load).
    measured_rate = max(matmul_rate(1), matmul_rate_wide())
    rate = args.matmul_gflops * 1e9 if args.matmul_gflops else measured_rate
    per_op = op_cost()
    cart_ppo, ant_ppo = ppo_settings("cartpole"), ppo_settings("ant")
    env_rate = {"cartpole": cartpole_env_rate(cart_ppo["envs"])}
    if any(parse(c)[0] == "ant" for c in measured_cells):
        env_rate["ant"] = physics_rate(ant_ppo["envs"], 1)
    print(f"rates (load {os.getloadavg()[0]:.2f}): float32 matmul {measured_rate / 1e9:.1f} GFLOP/s (best of "
          f"[8192,256]x[256,256] and [8192,1024]x[1024,1024])"
          + (f", the floor uses {rate / 1e9:.1f} (--matmul-gflops)" if args.matmul_gflops else "")
          + f"; fused LIF kernels {'on' if fused_lif else 'unavailable'}; one op {per_op * 1e6:.2f} us; "
          + "; ".join(f"{t} env {r:,.0f} env-steps/CPU-s" for t, r in env_rate.items()) + "\n")

    # FLOP count check against torch's counter on real updates.
    for cell in FLOP_CHECK:
        task, _, topo = parse(cell)
        ours, theirs = sum(flops(task, topo, cart_ppo).values()), counted_flops(cell)
        print(f"FLOP check {label(cell)}: counted analytically {ours:.4g}, torch.utils.flop_counter {theirs:.4g}")
        if ours != theirs:
            print("FLOP check failed: the analytic count does not match torch's")
            return 1
    print()

    # Op counts: measured cells themselves; the others by their net/depth representative.
    ops = {}
    for cell in dict.fromkeys([*measured_cells, *(op_rep(c) for c in all_cart)]):
        if parse(cell)[0] == "ant" or cell in measured_cells or parse(cell)[2][0] <= OP_WIDTH:
            ops[cell] = count_ops(cell)

    def rate_env(task: str) -> float:
        """CPU-seconds of one update's env-steps at the bare env's rate (the Ant's: zero controls)."""
        ppo = cart_ppo if task == "cartpole" else ant_ppo
        return ppo["rollouts"] * ppo["envs"] / env_rate.get(task, float("nan"))

    def floor(cell: str) -> dict[str, float]:
        task, _, topo = parse(cell)
        ppo = cart_ppo if task == "cartpole" else ant_ppo
        f = flops(task, topo, ppo)
        n_ops = ops.get(cell, ops.get(op_rep(cell)))
        # The Ant's physics on the states its policy visits, where this run measured them
        env = physics[cell] if cell in physics else rate_env(task)
        parts = {"flops": (f["rollout"] + f["update"]) / rate, "env": env, "ops": n_ops * per_op}
        return {**parts, "total": sum(parts.values()), "gflop": (f["rollout"] + f["update"]) / 1e9, "n_ops": n_ops}

    # Measured cells, with the peers in the same run.
    peers = [] if args.no_peers else [("reordered head grad", {"reordered_head_grad": True}),
                                      ("compiled ELU", {"compiled_elu": True}),
                                      ("fused layer", {"fused_layer": True}),
                                      ("fused layer + loss", {"fused_layer": True, "fused_loss": True})]
    print("| cell | GFLOP/update | ops/update | env ms | rollout ms | update ms | total ms | floor ms "
          "(FLOPs + env + ops) | measured / floor | goal | "
          + "".join(f"{name}: update ms (x) | " for name, _ in peers) + "load |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---|" + "---:|" * len(peers) + "---:|")
    results, speedups, peer_ratios, physics, physics_lines = {}, {name: [] for name, _ in peers}, [], {}, []
    for cell in measured_cells:
        task, net, topo = parse(cell)
        # The compiled ELU is the ANN's; the fused layer takes every cell: one-layer
        # nets on few inputs whole, the rest (the Ant's 60 inputs, deeper nets)
        # for the last activation and the heads.
        cell_peers = [(name, extra) for name, extra in peers if not (name == "compiled ELU" and net != "ann")]
        m, *measured = measure_side_by_side(cell, args.updates, [base, *({**base, **e} for _, e in cell_peers)])
        if m["physics"] > 0:
            physics[cell] = m["physics"]
            physics_lines.append(f"env of {label(cell)}: {1e3 * m['env']:.0f} ms, of which MuJoCo physics "
                                 f"{1e3 * m['physics']:.0f} ms on the states its policy visits (the floor's env "
                                 f"term; the same steps' zero-control physics: {1e3 * rate_env(task):.0f} ms)")
        fl = floor(cell)
        results[cell] = m
        ratio = m["total"] / fl["total"]
        goal = GOAL_CELL if task == "cartpole" else GOAL_ANT
        row = (f"| {label(cell)} | {fl['gflop']:.2f} | {fl['n_ops']:,} | {1e3 * m['env']:.0f} | {1e3 * m['rollout']:.0f} "
               f"| {1e3 * m['update']:.0f} | {1e3 * m['total']:.0f} | {1e3 * fl['total']:.0f} ({1e3 * fl['flops']:.0f} + "
               f"{1e3 * fl['env']:.0f} + {1e3 * fl['ops']:.0f}) | {ratio:.2f}x | {'met' if ratio <= goal else 'NOT met'} |")
        by_name = {name: p for (name, _), p in zip(cell_peers, measured)}
        for name, _ in peers:
            if name not in by_name:
                row += " - |"
                continue
            p = by_name[name]
            speedups[name].append((cell, m["update"] / p["update"]))
            # The environment is the same code under every setting, so the peer's
            # total takes the default's env time: its noise (the Ant's physics
            # varies with the contacts) is not the setting's.
            own = p["rollout"] + p["update"]
            peer_ratios.append((name, cell, (m["env"] + own) / fl["total"], (m["rollout"] + m["update"]) / own))
            row += f" {1e3 * p['update']:.0f} ({m['update'] / p['update']:.2f}x) |"
        print(row + f" {m['load']:.1f} |", flush=True)

    if physics_lines:
        print("\n" + "\n".join(physics_lines))

    if not (args.no_peers or args.no_memory_peer) and keep_freed_memory():
        print("\nglibc keeping freed memory (mallopt M_MMAP_MAX=0, M_TRIM_THRESHOLD=2^31-1), same cells, "
              "default settings, measured after the rest of this run:\n")
        print("| cell | update ms, default allocator | update ms, memory kept | x | total ms, memory kept | "
              "measured / floor, memory kept | load |")
        print("|---|---:|---:|---:|---:|---:|---:|")
        for cell in measured_cells:
            m, p = results[cell], measure(cell, args.updates, base)
            speedups.setdefault("memory kept", []).append((cell, m["update"] / p["update"]))
            print(f"| {label(cell)} | {1e3 * m['update']:.0f} | {1e3 * p['update']:.0f} | "
                  f"{m['update'] / p['update']:.2f}x | {1e3 * p['total']:.0f} | {p['total'] / floor(cell)['total']:.2f}x "
                  f"| {p['load']:.1f} |", flush=True)

    # The grid: the ledger's real run times against the floors, every cell.
    ledger = ledger_times(Path(args.ledger)) if Path(args.ledger).exists() else {}
    if ledger:
        updates = cart_ppo["updates"]
        print(f"\nThe Cartpole grid from the committed ledger ({Path(args.ledger).relative_to(ROOT)}): "
              f"train seconds of each finished run (wall, 1 thread, beside another worker) against "
              f"{updates} x the floor per update; x {SEEDS_PER_CELL} seeds per cell.\n")
        print("| cell | runs | median s/run | best s/run | floor s/run | median / floor | best / floor |")
        print("|---|---:|---:|---:|---:|---:|---:|")
        tot = {"median": 0.0, "best": 0.0, "floor": 0.0}
        worst = []
        for cell in all_cart:
            if cell not in ledger:
                continue
            med, best, n = ledger[cell]
            fl = updates * floor(cell)["total"]
            tot["median"] += SEEDS_PER_CELL * med
            tot["best"] += SEEDS_PER_CELL * best
            tot["floor"] += SEEDS_PER_CELL * fl
            worst.append((best / fl, cell))
            print(f"| {label(cell)} | {n} | {med:.1f} | {best:.1f} | {fl:.1f} | {med / fl:.2f}x | {best / fl:.2f}x |")
        print(f"\ngrid ({len(worst)} cells x {SEEDS_PER_CELL} seeds): ledger median {tot['median'] / 3600:.1f} "
              f"CPU-h, ledger best {tot['best'] / 3600:.1f} CPU-h, sum of floors {tot['floor'] / 3600:.2f} CPU-h")
        g_med, g_best = tot["median"] / tot["floor"], tot["best"] / tot["floor"]
        print(f"ratio grid ledger/floor: {g_med:.2f}x at each cell's median run "
              f"({'met' if g_med <= GOAL_GRID else 'NOT met'}), {g_best:.2f}x at its best "
              f"({'met' if g_best <= GOAL_GRID else 'NOT met'}); goal <= {GOAL_GRID}x on an idle machine")
        if min(worst)[0] < 1:
            print(f"(a figure below 1 in the last columns: that cell's best ledger run beat this run's floor, whose "
                  f"rates were measured at load {os.getloadavg()[0]:.1f}, below what the ledger's runs had; pass "
                  f"--matmul-gflops with an idle machine's rate, or rerun idle.)")
        within = sum(r <= GOAL_CELL for r, _ in worst)
        worst.sort(reverse=True)
        print(f"ratio cells within {GOAL_CELL}x of their floor (ledger best run): {within} of {len(worst)}; "
              f"farthest {', '.join(f'{label(c)} {r:.1f}x' for r, c in worst[:3])}")
    if results:
        cart = [(results[c]["total"] / floor(c)["total"], c) for c in results if parse(c)[0] == "cartpole"]
        ant = [(results[c]["total"] / floor(c)["total"], c) for c in results if parse(c)[0] == "ant"]
        # This process is one runnable task: above 1.5 something else ran beside it.
        load = max(results[c]["load"] for c in results)
        state = "idle apart from this benchmark" if load <= 1.5 else "not idle"
        for rows, goal, what in ((cart, GOAL_CELL, "Cartpole"), (ant, GOAL_ANT, "Ant")):
            if rows:
                met = sum(r <= goal for r, _ in rows)
                best, worst_ = min(rows), max(rows)
                print(f"ratio measured/floor, {what} cells measured here: {best[0]:.2f}x ({label(best[1])}) to "
                      f"{worst_[0]:.2f}x ({label(worst_[1])}); {met} of {len(rows)} within the goal {goal}x "
                      f"(load up to {load:.1f}, {state})")
    for name, rows in speedups.items():
        if rows:
            best = max(rows, key=lambda r: r[1])
            print(f"speed-up of the update, {name} over the default, same run: "
                  f"{min(r for _, r in rows):.2f}x to {best[1]:.2f}x ({label(best[0])})")
    for name, cell, ratio, whole in peer_ratios:
        goal = GOAL_CELL if parse(cell)[0] == "cartpole" else GOAL_ANT
        print(f"ratio measured/floor with {name}, {label(cell)}: {ratio:.2f}x, goal {goal}x "
              f"{'met' if ratio <= goal else 'NOT met'} (the default's env time; rollout + update "
              f"{whole:.2f}x faster than the default)")
    if fused_layer.available():
        activation_bound(measured_cells, all_cart, floor, results, peer_ratios, ledger, cart_ppo, ant_ppo)
    print(f"load(1m) at end: {os.getloadavg()[0]:.2f}")
    return 0


def activation_bound(measured_cells, all_cart, floor, results, peer_ratios, ledger, cart_ppo, ant_ppo) -> None:
    """What the goal's floor leaves out and every kernel must still do: the hidden activations.

    Per hidden unit and forward pass, the ANN's ELU at the fused kernel's own
    exp (cache-resident: its arithmetic, no memory), and the SNN's membrane,
    read and written at each rollout step and read again at each epoch, at
    this thread's streaming rates. ``(floor + term) / floor`` is then the
    lowest measured/floor any kernel computing them can reach."""
    elu_s = elu_cost()
    copy_rate, read_rate = stream_rates()

    def term(cell: str) -> float:
        task, net, topo = parse(cell)
        a = activations(topo, cart_ppo if task == "cartpole" else ant_ppo)
        if net == "ann":
            return (a["rollout"] + a["update"]) * elu_s
        return 8 * a["rollout"] / copy_rate + 4 * a["update"] / read_rate

    print(f"\nThe activation bound: the floor leaves out the hidden activations, which any kernel still computes "
          f"at every forward pass: the ANN's ELU at the fused kernel's own exp ({elu_s * 1e9:.2f} ns per element, "
          f"cache-resident, this run), the SNN's membrane read and written at each rollout step and read at each "
          f"epoch ({copy_rate / 1e9:.1f} GB/s read + write, {read_rate / 1e9:.1f} GB/s read, one thread, this run). "
          f"The lowest measured/floor a kernel can reach is (floor + term) / floor.\n")
    parts = {c: (floor(c)["total"], term(c)) for c in dict.fromkeys([*measured_cells, *all_cart])}  # (floor, term)
    best_peer: dict[str, float] = {}
    for name, cell, ratio, _ in peer_ratios:
        best_peer[cell] = min(best_peer.get(cell, float("inf")), ratio * parts[cell][0])
    print("| cell | floor ms | activation term ms | lowest reachable measured / floor | measured / (floor + term) "
          "| best setting: measured / (floor + term) |")
    print("|---|---:|---:|---:|---:|---:|")
    for cell in measured_cells:
        fl, t = parts[cell]
        peer = f"{best_peer[cell] / (fl + t):.2f}x" if cell in best_peer else "-"
        print(f"| {label(cell)} | {1e3 * fl:.0f} | {1e3 * t:.0f} | {(fl + t) / fl:.2f}x | "
              f"{results[cell]['total'] / (fl + t):.2f}x | {peer} |")
    bound = sorted(((fl + t) / fl, c) for c, (fl, t) in parts.items() if c in all_cart)
    out = [(r, c) for r, c in bound if r > GOAL_CELL]
    print(f"\nratio lowest reachable measured/floor above the goal {GOAL_CELL}x: {len(out)} of {len(bound)} Cartpole "
          f"cells, up to {bound[-1][0]:.2f}x ({label(bound[-1][1])})"
          + (f"; {', '.join(f'{label(c)} {r:.2f}x' for r, c in reversed(out[-6:]))}" if out else ""))
    if ledger:
        updates = cart_ppo["updates"]
        cells = [c for c in all_cart if c in ledger]
        floors = sum(SEEDS_PER_CELL * updates * parts[c][0] for c in cells)
        terms = sum(SEEDS_PER_CELL * updates * parts[c][1] for c in cells)
        best = sum(SEEDS_PER_CELL * ledger[c][1] for c in cells)
        print(f"grid with the activation term: floors {floors / 3600:.2f} CPU-h + term {terms / 3600:.2f} CPU-h; "
              f"ledger best / (floor + term) {best / (floors + terms):.2f}x, the grid's lowest reachable "
              f"{(floors + terms) / floors:.2f}x of its floor (goal {GOAL_GRID}x)")


def matmul_rate_wide(n: int = 1024, repeats: int = 3) -> float:
    """float32 FLOP per second of [8192, n] x [n, n] on this thread (best of ``repeats``)."""
    a, b = torch.randn(8192, n), torch.randn(n, n)
    best = float("inf")
    for _ in range(repeats):
        c0 = time.process_time()
        a @ b
        best = min(best, time.process_time() - c0)
    return 2 * 8192 * n * n / best


if __name__ == "__main__":
    sys.exit(main())
