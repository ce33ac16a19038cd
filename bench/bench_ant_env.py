"""Ant environment throughput on this CPU, against peers measured in the same run.

Rows (env-steps per second, one env-step = one control step of one env):

  ours            runners.envs.<task>, ``--envs`` envs, ``--threads`` MuJoCo threads,
                  random actions, observations/rewards/auto-reset included
  ours+SNN[64]    the same with an SNN [64] policy's inference in the loop
  batch.step      the bare mujoco.batch.Batch stepping of the same envs (no task code)
  rollout/step    mujoco.rollout, one call per control step (the other batch API)
  physics limit   one open-loop mujoco.rollout call over all steps, same states
  gym Sync(64)    gymnasium SyncVectorEnv of 64 Ant-v4 (ant_v4 only)
  gym Async(2)    gymnasium AsyncVectorEnv of 2 Ant-v4, one per core (ant_v4 only)

and the ratios the issue targets: ours / best Gymnasium vector env (>= 2.5x)
and ours / physics limit (>= 85%). Each row is the best of ``--repeats`` runs
(the machine is shared: the load average is printed before and after).

    python bench/bench_ant_env.py                 # ant_v4, 4096 envs, 2 threads
    python bench/bench_ant_env.py --task ant
"""
from __future__ import annotations

import argparse
import os

# Before torch loads OpenMP: spinning OpenMP threads steal the cores MuJoCo's
# batch threads step on (SPEC §6; measured here: -30% env throughput).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
import sys
import time
import warnings

import mujoco
import numpy as np
import torch
from mujoco import rollout

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from runners.envs import ant, ant_v4  # noqa: E402


CPU_RATE: dict[str, float] = {}
"""Row -> env-steps per CPU-second of this process (all its threads) in the
best run: a load-independent view of the cost, printed beside the wall rate."""


def best_rate(fn, work: int, repeats: int, row: str | None = None) -> float:
    """work units / best wall time of fn() over `repeats` runs."""
    best, best_cpu = float("inf"), float("inf")
    for _ in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        fn()
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        if wall < best:
            best, best_cpu = wall, cpu
    if row is not None:
        CPU_RATE[row] = work / max(best_cpu, 1e-9)
    return work / best


def bench_ours(mod, envs, steps, threads, repeats, policy=None):
    env = mod.make([0], envs, "cpu", nthread=threads)
    obs = env.reset()
    g = torch.Generator().manual_seed(0)
    actions = [torch.rand(1, envs, env.act_dim, generator=g) * 2 - 1 for _ in range(steps)]
    state = policy.initial_state(envs, "cpu") if policy is not None else None

    def run():
        nonlocal obs, state
        for a in actions:
            if policy is not None:
                with torch.no_grad():
                    mean, _, state = policy(obs, state)
                a = mean + a  # a stochastic action around the mean, as in a rollout
            obs, _, term, trunc = env.step(a)
            if policy is not None:
                state = state * ~(term | trunc)[..., None]

    env.step(actions[0])  # warm-up
    row = "ours" if policy is None else "ours+SNN[64]"
    return best_rate(run, envs * steps, repeats, row), env


def bench_batch(env, steps, repeats):
    """The same Batch as our env, stepped bare: physics plus its own copy-out."""
    sim = env.sim
    ctrl = np.random.default_rng(0).uniform(-1, 1, (sim.nsim, env.model.nu))

    def run():
        for _ in range(steps):
            sim._ctrl[:] = ctrl
            sim.batch.step(nstep=sim.nstep)

    return best_rate(run, sim.nsim * steps, repeats, "batch.step")


def _states(env):
    """[S, nstate] full-physics states of the env's simulations, now."""
    m = env.model
    d = mujoco.MjData(m)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    out = np.empty((env.sim.nsim, mujoco.mj_stateSize(m, spec)))
    q, v = env.sim.qpos.numpy(), env.sim.qvel.numpy()
    for i in range(env.sim.nsim):
        d.qpos[:], d.qvel[:] = q[i], v[i]
        mujoco.mj_getState(m, d, out[i], spec)
    return out


def bench_rollout(env, steps, threads, repeats):
    """(one call per control step, one open-loop call) rates with mujoco.rollout."""
    m, n, nstep = env.model, env.sim.nsim, env.sim.nstep
    datas = [mujoco.MjData(m) for _ in range(threads)]
    x0 = _states(env)
    ctrl = np.random.default_rng(0).uniform(-1, 1, (n, steps * nstep, m.nu))
    with rollout.Rollout(nthread=threads) as r:
        def per_step():
            x = x0
            for t in range(steps):
                st, _ = r.rollout(m, datas, x, ctrl[:, t * nstep:(t + 1) * nstep], nstep=nstep)
                x = st[:, -1]

        def open_loop():
            r.rollout(m, datas, x0, ctrl, nstep=steps * nstep)

        return (best_rate(per_step, n * steps, repeats, "rollout/step"),
                best_rate(open_loop, n * steps, repeats, "physics limit"))


def bench_gymnasium(kind: str, n: int, steps: int, repeats: int) -> float:
    import gymnasium as gym

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fns = [lambda: gym.make("Ant-v4") for _ in range(n)]
        vec = (gym.vector.SyncVectorEnv(fns) if kind == "sync"
               else gym.vector.AsyncVectorEnv(fns, context="fork"))
        vec.reset(seed=0)
        rng = np.random.default_rng(0)
        acts = rng.uniform(-1, 1, (steps, n, 8))

        def run():
            for a in acts:
                vec.step(a)

        rate = best_rate(run, n * steps, repeats, "gym Sync(64)" if kind == "sync" else None)
        vec.close()
    return rate


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", choices=["ant_v4", "ant"], default="ant_v4")
    ap.add_argument("--envs", type=int, default=4096)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=10, help="control steps per timed run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-policy", action="store_true", help="skip the SNN [64] row")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    mod = {"ant_v4": ant_v4, "ant": ant}[args.task]
    load0 = os.getloadavg()
    print(f"task {args.task}, {args.envs} envs, {args.threads} threads, {args.steps} steps x "
          f"best of {args.repeats}; load average before: {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}")

    rows = {}
    rows["ours"], env = bench_ours(mod, args.envs, args.steps, args.threads, args.repeats)
    rows["batch.step"] = bench_batch(env, args.steps, args.repeats)
    rows["rollout/step"], rows["physics limit"] = bench_rollout(env, args.steps, args.threads, args.repeats)
    if not args.no_policy:
        from runners.networks import build_model
        from runners.envs.base import member_generators

        snn = build_model("snn", 1, env.obs_dim, env.act_dim, [64], member_generators([0], "cpu", 2))
        rows["ours+SNN[64]"], _ = bench_ours(mod, args.envs, args.steps, args.threads,
                                             args.repeats, policy=snn)
    if args.task == "ant_v4":
        rows["gym Sync(64)"] = bench_gymnasium("sync", 64, max(args.steps, 20), args.repeats)
        rows["gym Async(2)"] = bench_gymnasium("async", 2, 300, args.repeats)

    print(f"  {'row':<16} {'env-steps/s':>12} {'per CPU-s':>10}")
    for k, v in rows.items():
        cpu = f"{CPU_RATE[k]:>10,.0f}" if k in CPU_RATE else f"{'n/a':>10}"
        print(f"  {k:<16} {v:>12,.0f} {cpu}")
    limit = rows["physics limit"]
    print(f"  ours / physics limit          {rows['ours'] / limit:6.1%}   (target >= 85%)")
    print(f"  ours / batch.step             {rows['ours'] / rows['batch.step']:6.1%}")
    print(f"  batch.step / rollout per step {rows['batch.step'] / rows['rollout/step']:6.2f}x")
    if "ours+SNN[64]" in rows:
        print(f"  ours+SNN[64] / ours           {rows['ours+SNN[64]'] / rows['ours']:6.1%}")
    if args.task == "ant_v4":
        best_gym = max(rows["gym Sync(64)"], rows["gym Async(2)"])
        print(f"  ours / best gymnasium vector  {rows['ours'] / best_gym:6.2f}x  (target >= 2.5x)")
        if "ours+SNN[64]" in rows:
            print(f"  ours+SNN[64] / best gymnasium {rows['ours+SNN[64]'] / best_gym:6.2f}x")
    load1 = os.getloadavg()
    print(f"load average after: {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")


if __name__ == "__main__":
    main()
