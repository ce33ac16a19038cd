"""The sweep's configuration schema: a tree of dataclasses, registered with
Hydra's ConfigStore as ``sweep_schema`` (the first entry of conf/config.yaml's
defaults, sweep/compose.py), so Hydra rejects unknown keys and wrong types
while composing. The per-network and PPO blocks *are* the runner's own
dataclasses (``runners.spec``): a field added there is configurable here
without a second copy. Also the choices the checks allow (sweep/validation.py)
and where the YAML tree is.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from omegaconf import MISSING

from runners.spec import SURROGATES, EnergyConfig, PopSANConfig, PPOConfig, SNNConfig, within
from runners.tasks import CONF_DIRS

def _conf_dir() -> Path:
    """conf/ of the checkout, or the copy an installed wheel carries as sweep/conf/."""
    here = Path(__file__).resolve().parent
    checkout = here.parent / "conf"
    return checkout if (checkout / "config.yaml").is_file() else here / "conf"


CONF_DIR = _conf_dir()
"""The YAML tree (conf/config.yaml and its groups)."""

DEFAULT_RUNNER = "runners:run_group"
GRID_ORDERS = ("rounds", "longest")
AXIS_SECTIONS = ("ppo", "snn", "popsan")
"""Where an extra grid axis (-m KEY=A,B) may point: the job spec's setting sections."""
MAX_SEEDS = 1_000
"""Seeds per cell at most: a typo such as seeds=100000000 is an error, not a
plan of 10^8 runs per cell that fills the memory before anything runs. A
1000-seed plan of the 60-cell Cartpole grid (60,000 runs) takes seconds;
10,000 took about a minute and a gigabyte, for a study no one runs."""
GROUPS = ("task", "ppo", "snn", "popsan", "grid", "executor", "search", "experiment")
"""Config groups: a directory of conf/ each; `GROUP=OPTION` picks a file."""

USER_CONF_DIRS: list[Path] = []
"""A user's own config folders (``--config-dir DIR``), searched after
:data:`CONF_DIR`; set for each command by :func:`use_config_dirs`."""


def search_dirs() -> list[Path]:
    """The config tree's folders in the order Hydra searches them: the
    package's conf/, the user's (``--config-dir``), the task plug-ins'
    (``runners.tasks.CONF_DIRS``)."""
    return [CONF_DIR, *USER_CONF_DIRS, *map(Path, CONF_DIRS)]


def use_config_dirs(dirs: list[str]) -> None:
    """Search ``dirs`` (each laid out as conf/: ``experiment/NAME.yaml``, ``ppo/NAME.yaml``, ...)
    after the package's conf/, for this command; [] for none. ConfigError for a
    folder that does not exist, or a file that has a name of the package's
    (Hydra would take the package's and ignore it)."""
    USER_CONF_DIRS.clear()
    folders = [Path(d).expanduser().resolve() for d in dirs]
    for folder in folders:
        if not folder.is_dir():
            raise ConfigError(f"--config-dir: {folder}: no such folder; allowed: a folder laid out as the "
                              f"package's conf/ (e.g. DIR/experiment/NAME.yaml)")
        for path in sorted(folder.glob("*/*.yaml")):
            if path.parent.name in GROUPS and (CONF_DIR / path.parent.name / path.name).is_file():
                raise ConfigError(f"--config-dir: {path} has the name of the package's "
                                  f"{path.parent.name}/{path.name}, which would be used instead; allowed: a name "
                                  "of its own (python -m sweep --help lists the package's)")
    USER_CONF_DIRS.extend(folders)


EXECUTORS = {
    "local": "sweep.executors.local:LocalPool",
    "ray": "sweep.executors.ray:RayExecutor",
    "slurm": "sweep.executors.slurm:SubmititExecutor",
}
"""The executor registry: ``executor.name`` -> "module:class" of an
:class:`sweep.executors.base.Executor`, built as ``cls(cfg, placement, folder)``
and imported only when a sweep runs (docs/executors.md)."""
SAMPLERS = ("tpe", "random")
PRUNERS = ("median", "threshold", "none")
SUBMITIT_CLUSTERS = ("slurm", "local", "debug")
LEDGER_JOURNALS = ("wal", "delete")
"""SQLite journal modes of the ledger (``ledger_journal``; sweep/ledger.py says why)."""


class ConfigError(ValueError):
    """A bad configuration, as one line naming the key and what is allowed."""


@dataclass
class TaskConfig:
    """The task trained by every run of the sweep (conf/task/NAME.yaml)."""

    name: str = MISSING
    """Task name: the file name under conf/task/ (cartpole, ant, ant_v4, tracking)."""
    nets: list[str] = field(default_factory=list)
    """Network types this task accepts; ``grid.nets`` must be a subset. Left
    empty in the task's YAML: composing fills in the task registry's
    (``runners.tasks``, ``Task.nets``), the one list of them."""
    options: dict[str, Any] = field(default_factory=dict)
    """Task-specific options, passed to the runner as ``RunSpec.task_options``."""


@dataclass
class GridConfig:
    """What is swept: network types x topologies (x seeds, top level)."""

    nets: list[str] = field(default_factory=lambda: ["ann", "snn"])
    """Network types, e.g. [ann, snn] (RL) or [sg, lsg] (tracking)."""
    topologies: list[list[int]] = field(default_factory=lambda: [[64]])
    """Hidden-layer widths per topology, e.g. [[64], [64, 64]]; each width >= 1."""
    order: str = "rounds"
    """Dispatch order. rounds: every cell's seed 0 (longest job first), then
    every cell's seed 1, ...: a sweep stopped after N rounds is a balanced
    N-seed study. longest: longest job first over the whole grid (the
    shortest tail when the sweep is sure to finish)."""


@dataclass
class ExecutorConfig:
    """Where jobs run. One schema for all executors; each uses its own fields."""

    name: str = "local"
    """local (worker processes here) | ray | slurm (submitit)."""
    workers: int = within(0, 4096, default=0)
    """Jobs in flight at once. local: 0 = one per core on cpu, gpus x jobs_per_gpu
    on cuda; ray: 0 = cluster CPUs / threads_per_worker; slurm: jobs queued at once."""
    threads_per_worker: int = within(0, 4096, default=0)
    """torch CPU threads per job; local: 0 = cores / workers (never oversubscribe);
    ray: CPUs reserved per task; slurm: cpus_per_task (0 = 1)."""
    jobs_per_gpu: int = within(1, default=1)
    """With device=cuda: jobs sharing one GPU (ray: each reserves 1/jobs_per_gpu)."""
    gpus: int = within(0, default=0)
    """local, device=cuda: GPUs to use; 0 = all visible."""
    address: str = ""
    """ray: "" starts a local instance; otherwise ray.init(address=...)."""
    cluster: str = "slurm"
    """slurm: submitit cluster, slurm | local (subprocesses here) | debug (in-process)."""
    partition: str = ""
    """slurm: partition ("" = the cluster's default)."""
    timeout_min: float = within(0, default=0.0)
    """Time limit per job attempt, in minutes; 0 = none. An attempt still
    running then is stopped (its worker killed, its Slurm job cancelled) and
    recorded as ``timed_out``, retried while ``max_attempts`` allows, the same
    on every executor. It counts from the runner's start in a local worker,
    from submission under Ray, and from the job's start under Slurm, where it
    is also the job's Slurm time limit (required, > 0; conf/executor/slurm.yaml: 240)."""
    requeues: int = within(0, 1000, default=3)
    """slurm: how many times a job that reaches its Slurm time limit is requeued
    (submitit's checkpoint/requeue) and goes on from its mid-run checkpoint, so a
    run may be longer than the limit; 0 = never (it is ``timed_out`` at the limit).
    With requeues > 0 the limit is Slurm's, per allocation, and the driver keeps
    no clock of its own. A job Slurm preempts or an admin requeues resumes the
    same way, whatever this says (docs/resume.md)."""
    signal_delay_s: int = within(10, 3600, default=90)
    """slurm: how long before the time limit Slurm warns the job (``--signal``);
    the job writes a checkpoint at the end of the update in progress, then
    submitit requeues it. Longer than one update of the slowest cell."""
    slurm: dict[str, Any] = field(default_factory=dict)
    """slurm: extra submitit parameters, passed as slurm_KEY=VALUE."""
    keep_freed_memory: bool = True
    """Every job's process keeps the memory it frees instead of handing large
    blocks back to the kernel (glibc ``mallopt``, runners/memory.py), so a big
    activation is not page-faulted in afresh, zeroed, at every step: Cartpole
    ANN [512]*4 spent 8% of an update's CPU time in 166k page faults, the wide
    cells' updates run up to 2x faster (bench/bench_roofline.py), and the bits
    are the same. A worker then holds the peak memory of the biggest job it
    ran until it exits; false for glibc's defaults."""
    poll_seconds: float = within(0, 3600, default=0.0)
    """How often the driver polls for finished jobs; 0 = executor default."""


@dataclass
class SearchConfig:
    """An Optuna study instead of the grid (conf/search/, sweep/search.py): one
    job per trial, ``seeds`` seeds stacked in it, the objective the median of
    their evaluation returns. Ranges are [low, high], both included; where a
    range field is declared ``within`` bounds, both ends must lie in them
    (:func:`check_spans`)."""

    enabled: bool = False
    """Run the study (``+experiment=cartpole_search``) instead of ``grid``."""
    study: str = ""
    """Study name in SWEEP/optuna.journal; "" = the sweep's ``name``."""
    n_trials: int = within(1, default=50)
    """Trials in the study in total, over every invocation (a rerun adds the
    missing ones); >= 1. Not part of the settings a rerun must match."""
    sampler: str = "tpe"
    """tpe (Optuna's TPESampler, constant liar with parallel trials) | random."""
    seed: int = 0
    """Sampler seed; a rerun offsets it by the trials already in the study."""
    startup_trials: int = within(0, default=10)
    """tpe: random trials before TPE models the results (n_startup_trials); >= 0."""
    pruner: str = "median"
    """median (MedianPruner) | threshold (ThresholdPruner, prune_below) | none."""
    pruner_startup_trials: int = within(0, default=5)
    """median: complete trials before any trial is pruned; >= 0."""
    pruner_warmup_updates: int = within(0, default=10)
    """PPO updates a trial runs before it may be pruned (n_warmup_steps); >= 0."""
    prune_below: float = 0.0
    """threshold: prune a trial whose median training return falls below this."""
    report_every: int = within(1, default=1)
    """The running job reports its training return to the trial every N PPO
    updates; >= 1. Each report appends to the journal with an fsync (~7 ms on
    this VM), against ~60 ms for a small Cartpole update at the paper's budget."""
    nets: list[str] = field(default_factory=lambda: ["ann", "snn"])
    """Network types to choose from; a subset of task.nets."""
    layers: list[int] = within(1, default_factory=lambda: [1, 4])
    """Hidden layers, integer range, low >= 1; every layer has the same width (as the paper's grid)."""
    widths: list[int] = within(1, default_factory=lambda: [2, 2048])
    """Neurons per hidden layer, integer range on a log scale; low >= 1."""
    decay: list[float] = within(0, 1, high_open=True, default_factory=lambda: [0.0, 0.95])
    """snn: membrane decay per tick, within [0, 1) (Table 1 uses 0.2)."""
    threshold: list[float] = within(0, low_open=True, default_factory=lambda: [0.05, 2.0])
    """snn: firing threshold, log scale; low > 0 (Table 1 uses 0.5)."""
    surrogates: list[str] = field(default_factory=lambda: list(SURROGATES))
    """snn: surrogate functions to choose from (rectangular | polynomial | sigmoid | gaussian)."""
    surrogate_width: list[float] = within(0, low_open=True, default_factory=lambda: [0.05, 2.0])
    """snn: surrogate peak width, log scale; low > 0 (Table 1 uses 0.5)."""


@dataclass
class ArmConfig:
    """A named variant of a network type: an entry of ``grid.nets`` that trains
    ``net`` with some settings of its own (e.g. PopSAN under its authors' PPO
    beside PopSAN under ours). Its runs carry the arm's name as their net."""

    net: str = MISSING
    """The network type it trains, an entry of ``task.nets``."""
    settings: dict[str, Any] = field(default_factory=dict)
    """Sections of the job spec (ppo, snn, popsan) -> the fields this arm sets;
    every other field is the sweep's. A whole preset fits too, e.g. in an
    experiment's defaults ``- /ppo@arms.NAME.settings.ppo: popsan_authors``."""


@dataclass
class SweepConfig:
    """One sweep: a grid of training runs, where they run and where results go."""

    name: str = "sweep"
    """Sweep name; the default folder is results/NAME."""
    results_dir: str = "results/sweep"
    """The sweep folder (ledger.sqlite, sweep.log, report/); relative to the cwd."""
    task: TaskConfig = field(default_factory=TaskConfig)
    grid: GridConfig = field(default_factory=GridConfig)
    seeds: int = within(1, MAX_SEEDS, default=20)
    """Seeds 0..seeds-1 per (net, topology)."""
    seeds_per_job: int = within(0, MAX_SEEDS, default=0)
    """K seeds trained stacked in one job; 0 = auto (1 on cpu, all seeds on cuda)."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    snn: SNNConfig = field(default_factory=SNNConfig)
    popsan: PopSANConfig = field(default_factory=PopSANConfig)
    energy: EnergyConfig = field(default_factory=EnergyConfig)
    """What each evaluation counts and the energy per operation it prices
    (``energy.mac_pj``, ``energy.ac_pj``, ``energy.count``; docs/energy.md)."""
    executor: ExecutorConfig = field(default_factory=ExecutorConfig)
    search: SearchConfig = field(default_factory=SearchConfig)
    device: str = "cpu"
    """cpu | cuda | cuda:N: where networks and torch environments live."""
    max_attempts: int = within(1, 100, default=3)
    """Attempts per job in one invocation before its runs are marked failed."""
    runner: str = DEFAULT_RUNNER
    """The job callable as "module:function": fn(spec: RunSpec, on_update=None) -> list[dict]."""
    dry_run: bool = False
    """Print the number of runs, the grouping and the first jobs; write nothing."""
    report: bool = True
    """Write the analysis report into the sweep folder at the end."""
    progress: bool = True
    """Show the progress bar (only on a terminal; a plain line per 10% otherwise)."""
    axes: dict[str, list[Any]] = field(default_factory=dict)
    """Extra grid axes: a setting under ppo., snn. or popsan. -> its values; the
    grid runs once per combination, in one folder and one ledger, each value
    part of its runs' identity (``python -m sweep -m snn.surrogate=a,b``)."""
    arms: dict[str, Any] = field(default_factory=dict)
    """Named network variants that ``grid.nets`` may list beside ``task.nets``:
    name -> an :class:`ArmConfig` (typed by :func:`load`: Hydra cannot add a
    key to a dict of dataclasses from the command line); their settings are
    part of the sweep's identity."""
    checkpoints: bool = False
    """Save each job's trained members under SWEEP/checkpoints/JOB_ID.pt."""
    resume_every_min: float = within(0, default=10.0)
    """Mid-run checkpoints: each RL job writes its whole training state under
    SWEEP/resume/ at least every this many minutes (>= 0; 0 = never), and an
    attempt after any stop continues from there, bit for bit (runners/resume.py).
    A finished job's are removed."""
    resume_every_updates: int = within(0, default=0)
    """Also one every this many PPO updates (>= 0; 0 = by time only)."""
    ledger_journal: str = "wal"
    """SQLite journal of the ledger: wal (fast, readers on this host) | delete
    (for a sweep folder on a network filesystem read from other hosts)."""
    compile_cache: str = ""
    """Where torch.compile (the SNN's fused LIF kernel) keeps what it compiled,
    for every job's worker: "" = this project's folder in the user's cache
    ($XDG_CACHE_HOME/sweep/compile, by default ~/.cache/sweep/compile); a path;
    or "torch" for torch's own default (torchinductor_USER in the system's
    temporary folder, shared with anything else that compiles there)."""
    trackers: list[str] = field(default_factory=lambda: ["tensorboard"])
    """Live learning curves of every run, written by its worker as it trains
    (sweep/trackers.py): tensorboard (event files under SWEEP/tracking/tensorboard/RUN_ID,
    against environment steps) or a "module:function" factory; [] for none."""


def options(group: str) -> list[str]:
    """The options of a config group: its YAML files' names, in every folder of :func:`search_dirs`."""
    return sorted({p.stem for d in search_dirs() for p in (d / group).glob("*.yaml")})


def compile_cache(c: SweepConfig) -> str:
    """The folder ``compile_cache`` names, absolute; "" for torch's own default."""
    if c.compile_cache == "torch":
        return ""
    if c.compile_cache:
        return str(Path(c.compile_cache).expanduser().resolve())
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return str(Path(base) / "sweep" / "compile")


def bad_value(key: str, value: str, allowed) -> None:
    raise ConfigError(f"{key}: unknown value {value}; allowed: {', '.join(map(str, allowed))}")
