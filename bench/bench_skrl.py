"""Our PPO vs skrl 1.4.3's PPO on the same Cartpole, network and hyperparameters.

Both train an ANN [32,32] (shared ELU trunk, linear heads, state-independent
log-std) on ``runners.envs.cartpole.Cartpole`` (1 member, 512 envs) with the
The Cartpole column of docs/paper-settings.md#ppo-settings. skrl sees the env through bench/skrl_adapter.py (a
Gymnasium vector env wrapped by skrl's GymnasiumWrapper) and trains with its
SequentialTrainer, as the paper did. Seeds alternate which library goes
first, so load drifts hit both. Both are evaluated by the same routine
(:func:`evaluate`: deterministic mean action, one 500-step episode in each of
512 fresh envs seeded seed + 10000).

Prints seconds per update in wall time and in CPU time of the process (1
thread, so CPU time is the work itself; on shared cores wall time also holds
what other processes took), split into the PPO update and the rollout; ours
with all seeds stacked in one job (per seed); the evaluation returns; the
ratios; and a teacher-forced check (:func:`check_same_update`) that both
libraries compute the same update from the same state and rollout. With
``--compile`` the same seeds also run ours with ``ppo.compile=true`` (the loss
through torch.compile), a third implementation in the same interleaved runs;
with ``--fused`` ours with ``ppo.fused_layer=true ppo.fused_loss=true`` (the C
kernels of runners/fused_layer.py and the written-out loss), another.
Target: ours >= 1.5x faster per update at an equal return (within 5%).

    python bench/bench_skrl.py [--seeds 16] [--updates 100] [--threads 1] [--compile] [--fused] [--quick] [--check-seed 1]
"""
from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch loads OpenMP (docs/executors.md#threads-and-timing-on-shared-cores)

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import getpass  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402

from bench.common import machine_line, set_threads  # noqa: E402
from runners.envs.cartpole import Cartpole  # noqa: E402
from runners.models import build_model  # noqa: E402
from runners.ppo import PPO, EpisodeTracker, train  # noqa: E402
from runners.rng import EVAL_SEED_OFFSET, Stream, member_generators  # noqa: E402
from runners.spec import PPOConfig  # noqa: E402

HIDDEN = [32, 32]


@torch.no_grad()
def evaluate(act, seeds: list[int], envs: int) -> list[float]:
    """Mean raw return of one deterministic episode in each of ``envs`` fresh
    Cartpoles per member, member k seeded ``seeds[k] + EVAL_SEED_OFFSET`` (as
    runners' evaluation). act: obs [K, envs, 4] raw -> mean action [K, envs, 1].
    Returns one value per member.
    """
    env = Cartpole([s + EVAL_SEED_OFFSET for s in seeds], envs)
    obs = env.reset()
    total = torch.zeros(len(seeds), envs)
    running = torch.ones(len(seeds), envs, dtype=torch.bool)
    for _ in range(env.max_episode_steps):
        obs, reward, terminated, truncated = env.step(act(obs))
        total += reward * running
        running &= ~(terminated | truncated)
        if not bool(running.any()):
            break
    return total.mean(1).tolist()


class Clock:
    """Accumulated wall and CPU seconds. CPU time (this process, 1 thread) is
    what the work costs; wall time also counts the time other processes on the
    shared cores took from it."""

    def __init__(self):
        self.wall = self.cpu = 0.0

    def __enter__(self):
        self._w, self._c = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc):
        self.wall += time.perf_counter() - self._w
        self.cpu += time.process_time() - self._c


def _timed(obj, name: str, clock: Clock) -> None:
    """Wrap obj.name so that its wall and CPU time accumulate into clock."""
    fn = getattr(obj, name)

    def wrapped(*a, **kw):
        with clock:
            return fn(*a, **kw)

    setattr(obj, name, wrapped)


def run_ours(seeds: list[int], cfg: PPOConfig) -> dict:
    """Our PPO on K = len(seeds) members stacked in one job (K = 1: one seed)."""
    env = Cartpole(seeds, cfg.envs)
    model = build_model("ann", len(seeds), env.obs_dim, env.act_dim, HIDDEN,
                        member_generators(seeds, "cpu", salt=Stream.INIT))
    model.choose_kernels(cfg)
    agent = PPO(model, cfg, env.obs_dim, torch.device("cpu"), member_generators(seeds, "cpu", salt=Stream.ACTIONS))
    upd, total = Clock(), Clock()
    _timed(agent, "update", upd)
    with total:
        curve = train(agent, env)
    rets = evaluate(lambda obs: agent.policy(obs, torch.zeros(*obs.shape[:2], 0))[0], seeds, cfg.envs)
    # The shared routine must agree with runners' own evaluation on the same env seeds.
    own = agent.evaluate(Cartpole([s + EVAL_SEED_OFFSET for s in seeds], cfg.envs)).tolist()
    assert max(abs(a - b) for a, b in zip(own, rets)) < 1e-3, (own, rets)
    return {"total": total, "update": upd, "updates": len(curve["update"]), "eval": rets}


def run_skrl(seed: int, cfg: PPOConfig) -> dict:
    from skrl.envs.wrappers.torch import wrap_env
    from skrl.trainers.torch import SequentialTrainer
    from skrl.utils import set_seed

    from bench.skrl_adapter import CartpoleVectorEnv, make_skrl_agent, skrl_mean_action

    set_seed(seed)  # skrl's network init and action noise come from the global torch stream
    env = wrap_env(CartpoleVectorEnv(seed, cfg.envs), wrapper="gymnasium", verbose=False)
    agent = make_skrl_agent(env, HIDDEN, cfg)
    trainer = SequentialTrainer(cfg={"timesteps": cfg.updates * cfg.rollouts, "headless": True,
                                     "disable_progressbar": True}, env=env, agents=agent)
    upd, total = Clock(), Clock()
    _timed(agent, "_update", upd)
    with total:
        trainer.train()
    return {"total": total, "update": upd, "updates": cfg.updates, "eval": evaluate(skrl_mean_action(agent), [seed], cfg.envs)}


def check_same_update(seed: int, cfg: PPOConfig) -> tuple[float, int]:
    """Teacher-forced semantics check. Our agent collects every rollout; before
    each update skrl's agent is given our whole state (parameters, Adam moments
    and step, learning rate, both scalers), then both update on that rollout.

    Returns (worst relative difference ||ours - skrl|| / ||skrl|| of any
    parameter tensor after any update, number of updates whose new learning
    rate differed). Float32 rounding alone gives ~1e-6; a semantic difference
    shows up as >= 1e-3 or a differing lr.
    """
    from skrl.envs.wrappers.torch import wrap_env

    from bench.skrl_adapter import CartpoleVectorEnv, make_skrl_agent

    env = Cartpole([seed], cfg.envs)
    model = build_model("ann", 1, env.obs_dim, env.act_dim, HIDDEN,
                        member_generators([seed], "cpu", salt=Stream.INIT))
    ours = PPO(model, cfg, env.obs_dim, torch.device("cpu"), member_generators([seed], "cpu", salt=Stream.ACTIONS))
    skrl_env = wrap_env(CartpoleVectorEnv(seed, cfg.envs), wrapper="gymnasium", verbose=False)
    theirs = make_skrl_agent(skrl_env, HIDDEN, cfg)
    theirs.init({"timesteps": cfg.updates * cfg.rollouts})
    # ours [K=1, in, out] weight, [1, 1, out] bias, [1, A] log-std -> skrl's nn.Linear layout
    names = {"trunk.0": "net.0", "trunk.1": "net.2", "actor": "mean_layer", "critic": "value_layer"}
    pairs = [(p, dict(theirs.policy.named_parameters())[
        "log_std_parameter" if n == "log_std" else names[n.rsplit(".", 1)[0]] + "." + n.rsplit(".", 1)[1]])
        for n, p in model.named_parameters()]
    slot = {id(p): i for i, p in enumerate(ours.opt.params)}

    def skrl_layout(x: torch.Tensor) -> torch.Tensor:
        return x[0].T if x.dim() == 3 and x.shape[1] > 1 else x.reshape(-1) if x.dim() == 3 else x[0]

    @torch.no_grad()
    def give_state():
        for p, q in pairs:
            q.copy_(skrl_layout(p))
            if ours.opt.t:
                i = slot[id(p)]
                theirs.optimizer.state[q] = {"step": torch.tensor(float(ours.opt.t)),
                                             "exp_avg": skrl_layout(ours.opt.m[i]).clone(),
                                             "exp_avg_sq": skrl_layout(ours.opt.v[i]).clone()}
        for group in theirs.optimizer.param_groups:
            group["lr"] = float(ours.opt.lr[0])
        for a, b in ((ours.obs_scaler, theirs._state_preprocessor), (ours.value_scaler, theirs._value_preprocessor)):
            b.running_mean.copy_(a.mean[0].double())
            b.running_variance.copy_(a.var[0].double())
            b.current_count.fill_(float(a.count[0, 0]))

    obs, state = env.reset(), model.initial_state(cfg.envs, "cpu")
    tracker = EpisodeTracker(torch.zeros(1, cfg.envs), torch.zeros(1, cfg.envs))
    worst, lr_differs = 0.0, 0
    for _ in range(cfg.updates):
        roll, obs, state = ours.collect(env, obs, state, tracker)
        give_state()
        for t in range(cfg.rollouts):
            theirs.memory.add_samples(
                states=roll.obs[t, 0], actions=roll.actions[t, 0], rewards=roll.rewards[t, 0, :, None],
                next_states=roll.obs[t, 0], terminated=roll.dones[t, 0, :, None],
                truncated=torch.zeros_like(roll.dones[t, 0, :, None]), log_prob=roll.log_prob[t, 0, :, None],
                values=roll.values[t, 0, :, None])
        theirs._current_next_states = obs[0]
        theirs.set_mode("train")
        theirs._update(0, cfg.updates * cfg.rollouts)
        theirs.set_mode("eval")
        ours.update(roll, obs, state)
        with torch.no_grad():
            for p, q in pairs:
                worst = max(worst, float((skrl_layout(p) - q).norm() / q.norm()))
        lr_skrl = theirs.optimizer.param_groups[0]["lr"]
        lr_differs += abs(float(ours.opt.lr[0]) - lr_skrl) > 1e-5 * lr_skrl
    return worst, lr_differs


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=16,
                    help="seeds per implementation (about 1 in 4 fails with either library: returns need many)")
    ap.add_argument("--updates", type=int, default=100)
    ap.add_argument("--envs", type=int, default=512)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--no-stack", action="store_true", help="skip ours with all seeds stacked in one job")
    ap.add_argument("--compile", action="store_true",
                    help="also ours with ppo.compile=true (a third implementation in the same runs); "
                         "its first compile is timed separately and excluded")
    ap.add_argument("--fused", action="store_true",
                    help="also ours with ppo.fused_layer=true ppo.fused_loss=true (another implementation in the same runs)")
    ap.add_argument("--quick", action="store_true", help="2 seeds (timing ratio; returns are indicative only)")
    ap.add_argument("--check-seed", type=int, default=1, help="seed of the teacher-forced update check (-1: skip)")
    args = ap.parse_args(argv)
    if args.quick:
        args.seeds = 2
    return args


def quiet_skrl() -> str:
    """Silence skrl's and torch's chatter; returns skrl's version."""
    warnings.filterwarnings("ignore", category=UserWarning)
    import logging

    import skrl

    skrl.logger.setLevel(logging.WARNING)
    return skrl.__version__


def implementations(cfg: PPOConfig, compile: bool, fused: bool = False) -> dict[str, PPOConfig | None]:
    """The implementations in run order, ours first and skrl (config None:
    it takes ``cfg``) last; with ``fused``, ours+fused after ours; with
    ``compile``, ours+compile before skrl, after its first compile, timed and
    printed here (excluded from the runs)."""
    impls: dict[str, PPOConfig | None] = {"ours": cfg}
    if fused:
        impls["ours+fused"] = dataclasses.replace(cfg, fused_layer=True, fused_loss=True)
    if compile:
        impls["ours+compile"] = dataclasses.replace(cfg, compile=True)
        cache = Path(os.environ.get("TORCHINDUCTOR_CACHE_DIR") or Path(tempfile.gettempdir()) /
                     f"torchinductor_{getpass.getuser()}")
        warm = cache.is_dir() and any(cache.iterdir())
        t0 = time.perf_counter()
        run_ours([0], dataclasses.replace(impls["ours+compile"], updates=1))
        print(f"ours+compile: ppo.compile=true, first compile and 1 update {time.perf_counter() - t0:.1f} s wall "
              f"({'warm' if warm else 'cold'} on-disk compile cache {cache}; excluded below: a sweep worker "
              f"pays it once per shape)\n")
    impls["skrl"] = None
    return impls


def run_interleaved(impls: dict[str, PPOConfig | None], cfg: PPOConfig, seeds: list[int]) -> dict[str, list[dict]]:
    """Every implementation on every seed, one seed at a time, even seeds in
    run order and odd seeds reversed (load drifts hit all); prints one table
    row per run as it ends. Returns the runs by implementation."""
    runs = {impl: [] for impl in impls}
    fns = {impl: (lambda seed: run_skrl(seed, cfg)) if c is None else (lambda seed, c=c: run_ours([seed], c))
           for impl, c in impls.items()}
    order = list(impls)
    print("| seed | impl | wall s/update | CPU s/update | CPU update | CPU rollout | eval return | load(1m) |")
    print("|---|---|---|---|---|---|---|---|")
    for seed in seeds:
        for impl in (order if seed % 2 == 0 else order[::-1]):
            r = fns[impl](seed)
            runs[impl].append(r)
            n = r["updates"]
            print(f"| {seed} | {impl} | {r['total'].wall / n:.4f} | {r['total'].cpu / n:.4f} | "
                  f"{r['update'].cpu / n:.4f} | {(r['total'].cpu - r['update'].cpu) / n:.4f} | "
                  f"{r['eval'][0]:.2f} | {os.getloadavg()[0]:.2f} |", flush=True)
    return runs


def run_stacked(seeds: list[int], cfg: PPOConfig) -> dict:
    """Ours with every seed stacked in one job; prints its row (per seed)."""
    stacked = run_ours(seeds, cfg)
    k, n = len(seeds), stacked["updates"]
    print(f"| {seeds[0]}..{seeds[-1]} | ours, {k} stacked (per seed) | {stacked['total'].wall / n / k:.4f} | "
          f"{stacked['total'].cpu / n / k:.4f} | {stacked['update'].cpu / n / k:.4f} | "
          f"{(stacked['total'].cpu - stacked['update'].cpu) / n / k:.4f} | "
          f"{', '.join(f'{x:.2f}' for x in stacked['eval'])} | {os.getloadavg()[0]:.2f} |", flush=True)
    return stacked


def median_per_update(runs: list[dict], f) -> float:
    """Median over runs of f(run) / its updates: seconds per update."""
    return statistics.median(f(r) / r["updates"] for r in runs)


def returns(runs: list[dict]) -> list[float]:
    """The evaluation return of each (one-member) run."""
    return [r["eval"][0] for r in runs]


def print_summary(runs: dict[str, list[dict]]) -> None:
    """One row per implementation: median times per update and the returns."""
    print("\n| impl | median wall s/update | median CPU s/update | CPU update | CPU rollout | "
          "mean eval return | median eval return | min | seeds >= 475 |")
    print("|---|---|---|---|---|---|---|---|---|")
    for impl, rs in runs.items():
        x = returns(rs)
        print(f"| {impl} | {median_per_update(rs, lambda r: r['total'].wall):.4f} | "
              f"{median_per_update(rs, lambda r: r['total'].cpu):.4f} | "
              f"{median_per_update(rs, lambda r: r['update'].cpu):.4f} | "
              f"{median_per_update(rs, lambda r: r['total'].cpu - r['update'].cpu):.4f} | {statistics.mean(x):.2f} | "
              f"{statistics.median(x):.2f} | {min(x):.2f} | {sum(v >= 475 for v in x)}/{len(x)} |")
    print()


def print_ratios(runs: dict[str, list[dict]], stacked: dict | None, n_seeds: int) -> None:
    """The ratio lines: skrl's time per update over each of ours (target >=
    1.5x), over ours stacked, and each of ours' returns over skrl's (within 5%)."""
    ours = [impl for impl in runs if impl != "skrl"]
    for impl in ours:
        def ratio(f):
            return median_per_update(runs["skrl"], f) / median_per_update(runs[impl], f)

        wall, cpu = ratio(lambda r: r["total"].wall), ratio(lambda r: r["total"].cpu)
        print(f"ratio skrl/{impl} s/update: wall {wall:.2f}x, CPU {cpu:.2f}x "
              f"(update {ratio(lambda r: r['update'].cpu):.2f}x, "
              f"rollout {ratio(lambda r: r['total'].cpu - r['update'].cpu):.2f}x CPU); "
              f"target >= 1.5x: {'met' if min(wall, cpu) >= 1.5 else 'NOT met'}")
    if stacked is not None:
        per_seed = stacked["total"].cpu / stacked["updates"] / n_seeds
        print(f"ratio skrl/ours-{n_seeds}-stacked CPU s/update per seed: "
              f"{median_per_update(runs['skrl'], lambda r: r['total'].cpu) / per_seed:.2f}x")
    for impl in ours:
        mean_r = statistics.mean(returns(runs[impl])) / statistics.mean(returns(runs["skrl"]))
        med_r = statistics.median(returns(runs[impl])) / statistics.median(returns(runs["skrl"]))
        print(f"ratio {impl}/skrl eval return: median {med_r:.3f}, mean {mean_r:.3f}; within 5%: "
              f"median {'yes' if abs(med_r - 1) <= 0.05 else 'NO'}, mean {'yes' if abs(mean_r - 1) <= 0.05 else 'NO'}"
              + (f" (only {n_seeds} seeds: a seed that fails, as some do with either library, decides it)"
                 if n_seeds < 16 else ""))


def print_update_check(seed: int, cfg: PPOConfig) -> None:
    """The teacher-forced check's line (:func:`check_same_update`)."""
    worst, lr_differs = check_same_update(seed, cfg)
    print(f"same-update check (seed {seed}, {cfg.updates} teacher-forced updates on our rollouts): "
          f"worst relative parameter difference {worst:.1e}, updates with a different lr {lr_differs}/{cfg.updates} "
          f"({'same semantics' if worst < 1e-3 and not lr_differs else 'DIFFERENT'})")


def main() -> None:
    args = parse_args()
    set_threads(args.threads)
    skrl_version = quiet_skrl()
    cfg = PPOConfig(envs=args.envs, updates=args.updates)
    seeds = list(range(args.seeds))
    print(machine_line(args.threads), f"OMP_WAIT_POLICY={os.environ.get('OMP_WAIT_POLICY')}",
          f"skrl={skrl_version}")
    print(f"ANN {HIDDEN}, {cfg.envs} envs x {cfg.rollouts} rollouts x {cfg.updates} updates, "
          f"{cfg.learning_epochs} epochs, {cfg.mini_batches} minibatch, seeds {seeds[0]}..{seeds[-1]}\n")
    runs = run_interleaved(implementations(cfg, args.compile, args.fused), cfg, seeds)
    stacked = run_stacked(seeds, cfg) if not args.no_stack and args.seeds > 1 else None
    print_summary(runs)
    print_ratios(runs, stacked, args.seeds)
    if args.check_seed >= 0:
        print_update_check(args.check_seed, cfg)
    print(f"load(1m) at end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
