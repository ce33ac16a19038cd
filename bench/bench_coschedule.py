"""What a big cell loses beside other work, and whether placement wins it back.

Each scenario starts one to two processes, each a Cartpole (or Ant) cell of
bench_roofline.py at its paper settings, one member. Every process warms up
(one update), then waits until all of its scenario are warm, so the timed
updates overlap; each times ``--updates`` rollouts + updates (wall seconds per
update, median) and then keeps training until all have reported. Scenarios:

- **alone**: each cell by itself, the reference of every ratio;
- **pairs**: the big FLOP-bound cell (``--big``, default ANN [1024, 1024])
  beside a copy of itself, beside the widest, memory-bound cell (``--wide``,
  ANN [2048]) and beside a small, overhead-bound cell (``--small``, ANN [8]),
  each unpinned (the kernel's scheduler places them) and pinned (one process
  per core, ``os.sched_setaffinity``, as a pinned worker would be);
- **threads**: one process with 2 threads against two processes with one,
  for the big cell, as throughput (updates per second of the machine);
- **glibc's default allocator**: every row above keeps freed memory, as a
  sweep's job processes do (``executor.keep_freed_memory``, runners/memory.py);
  the alone and pair rows again without it, where every large tensor is
  page-faulted in afresh, kernel work that may contend across cores.

The slowdown of a process in a pair is its time per update over its time
alone in the same run. Run it on an otherwise idle machine: anything else
running is a third party in every pair (the load is printed beside each row).

    python bench/bench_coschedule.py [--updates 3] [--big cartpole:ann:1024x1024]
                                     [--wide cartpole:ann:2048] [--small cartpole:ann:8] [--quick]
"""
from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch loads OpenMP

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

KEEP_ENV = "SWEEP_KEEP_FREED_MEMORY"  # runners.memory.KEEP_ENV: this parent never imports runners (and torch)


def child(cell: str, updates: int, threads: int) -> int:
    """One process of a scenario: warm up, say READY, wait for GO, time, report, keep training."""
    from bench.bench_roofline import Job
    from bench.common import set_threads

    set_threads(threads)
    job = Job(cell)
    job.update()
    print("READY", flush=True)
    sys.stdin.readline()
    walls, cpus = [], []
    for _ in range(updates):
        c0 = time.process_time()
        walls.append(job.update()["wall"])
        cpus.append(time.process_time() - c0)
    print(json.dumps({"wall": statistics.median(walls), "cpu": statistics.median(cpus),
                      "load": os.getloadavg()[0]}), flush=True)
    while True:  # a partner until the parent ends this process
        job.update()


@dataclass
class Proc:
    cell: str
    core: int | None = None
    threads: int = 1
    keep: bool = True


@dataclass
class Scenario:
    name: str
    procs: list[Proc] = field(default_factory=list)


def run_scenario(sc: Scenario, updates: int) -> list[dict]:
    """Start every process of ``sc``, release them together, return their reports (in order)."""
    procs = []
    for p in sc.procs:
        env = dict(os.environ, OMP_WAIT_POLICY="PASSIVE", **{KEEP_ENV: "1" if p.keep else "0"})
        core = p.core
        procs.append(subprocess.Popen(
            [sys.executable, __file__, "--child", p.cell, "--updates", str(updates), "--threads", str(p.threads)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env, cwd=ROOT,
            preexec_fn=(lambda c=core: os.sched_setaffinity(0, {c})) if core is not None else None))
    try:
        for pr in procs:
            line = pr.stdout.readline()
            if line.strip() != "READY":
                raise RuntimeError(f"{sc.name}: a child did not start ({line!r}, exit {pr.poll()})")
        for pr in procs:
            pr.stdin.write("GO\n")
            pr.stdin.flush()
        return [json.loads(pr.stdout.readline()) for pr in procs]
    finally:
        for pr in procs:
            pr.kill()
            pr.wait()


def label(cell: str) -> str:
    task, net, topo = cell.split(":")
    return f"{net.upper()} [{topo.replace('x', ', ')}]"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--child", default="", help=argparse.SUPPRESS)
    ap.add_argument("--threads", type=int, default=1, help=argparse.SUPPRESS)
    ap.add_argument("--updates", type=int, default=3, help="timed updates per process, after one warm-up")
    ap.add_argument("--big", default="cartpole:ann:1024x1024")
    ap.add_argument("--wide", default="cartpole:ann:2048")
    ap.add_argument("--small", default="cartpole:ann:8")
    ap.add_argument("--quick", action="store_true", help="leave out the pinned and kept-memory pairs")
    args = ap.parse_args()
    if args.child:
        return child(args.child, args.updates, args.threads)
    if args.updates < 1:
        ap.exit(2, "--updates: must be >= 1\n")
    cores = sorted(os.sched_getaffinity(0))
    if len(cores) < 2:
        print(f"only {len(cores)} core(s) available: nothing to co-schedule")
        return 0
    c0, c1 = cores[:2]
    big, wide, small = args.big, args.wide, args.small

    from bench.common import machine_line

    print(machine_line(1), f"OMP_WAIT_POLICY={os.environ.get('OMP_WAIT_POLICY')}")
    print(f"\n{args.updates} timed update(s) per process after a warm-up; wall seconds per update (median); "
          f"cores {c0},{c1}\n")
    partners = [("itself", big), ("the wide cell", wide), ("the small cell", small)]
    scenarios = [Scenario(f"alone {label(c)}", [Proc(c)]) for c in (big, wide, small)]
    for name, other in partners:
        scenarios.append(Scenario(f"{label(big)} beside {name}, unpinned", [Proc(big), Proc(other)]))
        if not args.quick:
            scenarios.append(Scenario(f"{label(big)} beside {name}, pinned",
                                      [Proc(big, core=c0), Proc(other, core=c1)]))
    scenarios.append(Scenario(f"{label(big)} with 2 threads", [Proc(big, threads=2)]))
    if not args.quick:
        for c in (big, wide):
            scenarios.append(Scenario(f"alone {label(c)}, default allocator", [Proc(c, keep=False)]))
        for name, other in partners[:2]:
            scenarios.append(Scenario(f"{label(big)} beside {name}, unpinned, default allocator",
                                      [Proc(big, keep=False), Proc(other, keep=False)]))
    results = {}
    print("| scenario | process | wall s/update | CPU s/update | slowdown vs alone | load |")
    print("|---|---|---:|---:|---:|---:|")
    alone: dict[tuple[str, bool], float] = {}
    for sc in scenarios:
        reports = run_scenario(sc, args.updates)
        results[sc.name] = reports
        for p, r in zip(sc.procs, reports):
            if len(sc.procs) == 1 and p.threads == 1:
                alone[(p.cell, p.keep)] = r["wall"]
            ref = alone.get((p.cell, p.keep))
            slow = f"{r['wall'] / ref:.2f}x" if ref and len(sc.procs) > 1 else "-"
            where = f"core {p.core}" if p.core is not None else "any core"
            print(f"| {sc.name} | {label(p.cell)}, {p.threads} thread(s), {where} | {r['wall']:.3f} | "
                  f"{r['cpu']:.3f} | {slow} | {r['load']:.1f} |", flush=True)
    print()

    scenarios_by = {sc.name: sc for sc in scenarios}

    def slowdown(name: str, i: int = 0, keep: bool = True) -> float:
        return results[name][i]["wall"] / alone[(scenarios_by[name].procs[i].cell, keep)]

    for name, _ in partners:
        un = f"{label(big)} beside {name}, unpinned"
        print(f"ratio slowdown of {label(big)} beside {name}, unpinned: {slowdown(un):.2f}x")
        pin = f"{label(big)} beside {name}, pinned"
        if pin in results:
            print(f"ratio speed-up from pinning, {label(big)} beside {name}: {slowdown(un) / slowdown(pin):.2f}x")
    two = results[f"{label(big)} with 2 threads"][0]["wall"]
    pair = results[f"{label(big)} beside itself, unpinned"]
    pair_rate = sum(1 / r["wall"] for r in pair)
    print(f"ratio throughput of two 1-thread processes over one 2-thread process ({label(big)}): "
          f"{pair_rate * two:.2f}x ({pair_rate:.3f} against {1 / two:.3f} updates/s)")
    if not args.quick:
        for name, _ in partners[:2]:
            un = f"{label(big)} beside {name}, unpinned"
            default = f"{un}, default allocator"
            print(f"ratio slowdown of {label(big)} beside {name} with glibc's default allocator: "
                  f"{slowdown(default, keep=False):.2f}x (memory kept {slowdown(un):.2f}x)")
        for c in (big, wide):
            print(f"ratio speed-up from kept memory, {label(c)} alone: "
                  f"{alone[(c, False)] / alone[(c, True)]:.2f}x")
    print(f"load(1m) at end: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
