"""The plain specification of one training job: a group of K seeds of one
(task, network type, topology).

`runners` knows nothing of Hydra: the sweep (or a user, or a test) builds a
:class:`RunSpec` from a plain dict with :meth:`RunSpec.from_dict`, and
:func:`runners.run_group` trains it. Defaults here are the Cartpole values of
paper Table 1 and skrl's example (docs/paper-settings.md#ppo-settings); the YAML under ``conf/`` carries the per-task numbers
with their table citations.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

def within(low: float | None = None, high: float | None = None, *, low_open: bool = False,
           high_open: bool = False, default=dataclasses.MISSING, default_factory=dataclasses.MISSING):
    """A dataclass field whose value must lie in [low, high] (an end open with
    ``low_open`` / ``high_open``; None = unbounded). The range is written here
    once, next to the field; :func:`check_ranges` enforces every such field.

        envs: int = within(1, default=512)
    """
    return field(default=default, default_factory=default_factory,
                 metadata={"range": (low, high, low_open, high_open)})


def describe_range(rng: tuple) -> str:
    """(0, 1, False, True) -> 'within [0, 1)'; (1, None, ...) -> '>= 1'."""
    low, high, low_open, high_open = rng
    if high is None:
        return f"{'>' if low_open else '>='} {_number(low)}"
    if low is None:
        return f"{'<' if high_open else '<='} {_number(high)}"
    return f"within {'(' if low_open else '['}{_number(low)}, {_number(high)}{')' if high_open else ']'}"


def _number(v: float) -> str:
    """1 -> '1', 16777216 -> '16777216', 0.05 -> '0.05'."""
    return str(int(v)) if float(v).is_integer() else f"{v:g}"


def in_range(value: float, rng: tuple) -> bool:
    """Whether ``value`` lies in a :func:`within` range ``(low, high, low_open,
    high_open)``; NaN never does. in_range(1.0, (0, 1, False, True)) -> False."""
    low, high, low_open, high_open = rng
    return value == value and (low is None or (value > low if low_open else value >= low)) \
        and (high is None or (value < high if high_open else value <= high))


def check_ranges(obj, prefix: str = "") -> None:
    """Raise ValueError('key: value; allowed: RANGE') for the first field of
    ``obj`` (a dataclass, nested ones included) outside its :func:`within` range."""
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            check_ranges(value, f"{prefix}{f.name}.")
            continue
        rng = f.metadata.get("range")
        if rng is None or isinstance(value, bool) or not isinstance(value, (int, float)):
            continue
        if not in_range(value, rng):
            raise ValueError(f"{prefix}{f.name}: {value!r}; allowed: {describe_range(rng)}")


EVAL_SEED_OFFSET = 10_000
"""Evaluation environments are built for member seeds ``seed + EVAL_SEED_OFFSET``,
so their initial states come from streams of their own, disjoint from
training's as long as every member seed is below it (runners/validation.py)."""

SURROGATES = ("rectangular", "polynomial", "sigmoid", "gaussian")
RESETS = ("hard", "soft")
VALUE_SCALER_UPDATES = ("values_and_returns", "returns")


@dataclass
class PPOConfig:
    """PPO settings with skrl 1.4 semantics (docs/ppo.md)."""

    envs: int = within(1, 2 ** 24, default=512)
    """Training environments per member, within [1, 2^24] (and a rollout over
    all members at most 2^31 samples, runners/validation.py)."""
    rollouts: int = within(1, 2 ** 20, default=16)
    """Environment steps per member per update (rollout length), within [1, 2^20]."""
    updates: int = within(1, 2 ** 31, default=100)
    """Number of PPO updates (training length = envs * rollouts * updates), within [1, 2^31]."""
    learning_epochs: int = within(1, 10_000, default=8)
    """Passes over each rollout, within [1, 10000]."""
    mini_batches: int = within(1, 2 ** 31, default=1)
    """Minibatches per epoch (divides envs * rollouts / bptt): contiguous
    time-major slices, or a fresh per-member shuffle each epoch (``shuffle``)."""
    shuffle: bool = False
    """Minibatches from a per-member random permutation of the rollout's
    sequences, drawn anew each epoch (SB3/CleanRL; PopSAN's PPO samples
    minibatches at random). False: contiguous slices (skrl, docs/ppo.md#minibatches-and-sequences)."""
    discount: float = within(0, 1, default=0.99)
    """Discount factor gamma in [0, 1]."""
    gae_lambda: float = within(0, 1, default=0.95)
    """GAE lambda in [0, 1]."""
    learning_rate: float = within(0, low_open=True, default=3e-4)
    """Initial Adam learning rate (> 0)."""
    critic_learning_rate: float = within(0, default=0.0)
    """The critic's learning rate where the net has a critic of its own
    (popsan); 0 = ``learning_rate`` (one rate for all parameters, skrl). It
    keeps its ratio to ``learning_rate`` under the KL-adaptive schedule, whose
    clamps ``lr_min``/``lr_max`` bound ``learning_rate``: the critic's rate is
    the clamped rate times that ratio, so it may sit outside them."""
    kl_target: float = within(0, default=0.008)
    """KL-adaptive LR target: lr/1.5 above 2x, lr*1.5 below 1/2x; 0 disables."""
    lr_min: float = within(0, low_open=True, default=1e-6)
    """Lower clamp of the KL-adaptive learning rate."""
    lr_max: float = within(0, low_open=True, default=1e-2)
    """Upper clamp of the KL-adaptive learning rate."""
    grad_norm_clip: float = within(0, default=1.0)
    """Per-member global gradient-norm clip; 0 disables (Ant)."""
    ratio_clip: float = within(0, low_open=True, default=0.2)
    """PPO probability-ratio clip epsilon."""
    value_clip: float = within(0, default=0.2)
    """Clip of the predicted value around the stored one; 0 disables."""
    entropy_scale: float = within(0, default=0.0)
    """Entropy bonus coefficient."""
    value_loss_scale: float = within(0, default=2.0)
    """Coefficient of the value loss."""
    reward_scale: float = within(0, low_open=True, default=0.1)
    """Rewards are multiplied by this before GAE (skrl's rewards_shaper)."""
    scaler_clip: float = within(0, low_open=True, default=5.0)
    """Clip of the running standard scalers (observations and values)."""
    state_scaler: bool = True
    """Scale observations with a running standard scaler (skrl). False: the
    network sees the raw observation (PopSAN's PPO, whose normaliser is never
    updated from its identity start)."""
    value_scaler: bool = True
    """The critic predicts values in a running standard scale (skrl). False: it
    regresses the raw returns (PopSAN's PPO)."""
    value_scaler_update: str = "values_and_returns"
    """What the value scaler's running statistics absorb at each update.
    values_and_returns (skrl 1.4): the rollout's predicted values, then the
    bootstrapped returns. returns: the returns only, so the critic's own
    predictions never feed the scale they are denormalised with
    (REPRODUCTION.md, "can the collapses be removed?": it does not remove them)."""
    bptt: int = within(1, 2 ** 20, default=1)
    """Sequence length L for recurrent state at update time; divides rollouts."""
    eval_envs: int = within(0, 2 ** 24, default=0)
    """Evaluation environments per member; 0 means the same as ``envs``."""
    eval: bool = True
    """Run the deterministic evaluation phase after training (the final policy,
    and the best checkpoint's if ``checkpoint_interval`` > 0)."""
    checkpoint_interval: int = within(0, default=80)
    """skrl's ``experiment.checkpoint_interval``, in environment steps (>= 0, a
    multiple of ``rollouts``): how often the best-checkpoint rule
    (``ppo.BestCheckpoint``) scores the policy; 0 = no best checkpoint. skrl's
    Isaac Gym Cartpole example: 80 (every 5 updates)."""
    write_interval: int = within(1, default=16)
    """skrl's ``experiment.write_interval``, in environment steps (>= 1): the
    window of the training-return series that a checkpoint's score averages.
    skrl's Cartpole example: 16."""
    chunk_samples: int = within(-1, default=0)
    """Most samples (over all members) in one forward/backward; larger
    minibatches accumulate gradients over chunks (the same gradient, a
    cache-sized working set for stacked members on a CPU). 0 = auto: 8192 on
    CPU, no chunking on GPU; -1 = never chunk."""
    compile: bool = False
    """Compile the PPO loss with ``torch.compile`` (same arithmetic, fused
    kernels). Measured on the 2-core CPU for the Cartpole ANN [32,32]: about
    1.2x faster per update than eager. Each shape compiles once per process,
    28 s cold or ~5 s from the on-disk cache, and later jobs in the same
    worker reuse it (bench/bench_skrl.py --compile)."""
    compiled_elu: bool = False
    """ANN hidden layers' ELU as one compiled kernel (runners/dense_kernels.py):
    within 1.2e-7 (one float32 ulp of 1) of ATen's ELU but not the same bits, so off by
    default (every recorded run used ATen's); faster per update where ELU is
    a large share (bench/bench_roofline.py)."""
    reordered_head_grad: bool = False
    """Form the actor/critic heads' weight gradient as (g^T x)^T instead of
    x^T g (runners/dense_kernels.py): the same bits for a one-action head
    (Cartpole), possibly not with more actions (Ant), so off by default;
    several times faster for the wide single-layer cells."""
    fused_layer: bool = False
    """CPU runs: a net's last hidden activation (ELU, or one LIF tick) and the
    heads' product, forward and weight gradient, as one C kernel built with
    the system's compiler (runners/fused_layer.py). One-layer nets on at most
    8 inputs (Cartpole's) take their whole layer in it and never write a
    [batch, width] tensor in the update; other nets (Ant-v4's 27 inputs, the
    Ant's 60, deeper nets) keep ATen's matmuls for their layers and take the
    last activation and the heads in it, which replaces an ELU pass, its
    gradient pass and the skinny head products; a deep ANN's other hidden
    layers take the kernel's ELU. Within float32 rounding of ATen's path
    (its own exp and summation order) but not the same bits, so off by
    default; faster per update for every cell it applies to (several times
    for Cartpole's wide single-layer cells). GPU runs, SNN settings the
    kernel lacks (ticks > 1, the sigmoid and gaussian surrogates, learnable
    LIF constants) and steps whose membrane carries a gradient (bptt > 1)
    take the usual path (bench/bench_roofline.py)."""
    fused_loss: bool = False
    """The clipped PPO loss as one autograd node with its gradient written
    out (runners/ppo_loss.py): about 55 ops per optimizer step instead of
    about 95, for a small net a large share of its step on a CPU and of its
    kernel launches on a GPU. Within float32 rounding of autograd's loss but
    not the same bits (another op order), so off by default; any net, task
    and device (bench/bench_roofline.py)."""


@dataclass
class SNNConfig:
    """LIF settings of the SNN (docs/networks.md#lif-neurons, paper Table 1)."""

    decay: float = within(0, 1, high_open=True, default=0.2)
    """Membrane decay per tick, in [0, 1)."""
    threshold: float = within(0, low_open=True, default=0.5)
    """Firing threshold v_thr (> 0)."""
    surrogate: str = "rectangular"
    """Surrogate gradient: rectangular | polynomial | sigmoid | gaussian."""
    width: float = within(0, low_open=True, default=0.5)
    """Surrogate peak width a (> 0)."""
    detach_reset: bool = False
    """Stop the gradient through the reset term (STBP: false)."""
    reset: str = "hard"
    """hard: v -> 0 after a spike (paper); soft: subtract the threshold (Eq. 10)."""
    ticks: int = within(1, 1000, default=1)
    """Network ticks per environment step, within [1, 1000]."""
    fused: bool = True
    """Run a spiking tick whose previous membrane carries no gradient (every
    rollout step; updates with ppo.bptt 1) as two fused kernels
    (runners/lif_kernel.py): the same values and gradients bit for bit on the
    CPU, ~2x faster SNN updates there. Falls back to plain operations where
    torch.compile has no working compiler."""


@dataclass
class PopSANConfig:
    """PopSAN constants (docs/networks.md#popsan, Tang et al. 2020)."""

    pop_size: int = within(1, 4096, default=10)
    """Encoder neurons per observation dimension, within [1, 4096]."""
    mean_range: float = within(0, low_open=True, default=3.0)
    """Encoder means evenly spaced on [-mean_range, mean_range]; > 0."""
    std: float = within(0, low_open=True, default=0.3872983346207417)
    """Initial encoder std, sqrt(0.15); > 0."""
    out_pop: int = within(1, 4096, default=10)
    """Output spiking neurons per action, within [1, 4096]."""
    ticks: int = within(1, 1000, default=5)
    """Timesteps T per forward, within [1, 1000]."""
    current_decay: float = within(0, 1, default=0.5)
    """Synaptic current decay per tick, within [0, 1]."""
    voltage_decay: float = within(0, 1, default=0.75)
    """Membrane voltage decay per tick, within [0, 1]."""
    threshold: float = within(0, low_open=True, default=0.5)
    """Firing threshold of the LIF neurons; > 0."""
    encoder_threshold: float = within(0, 1, low_open=True, default=0.999)
    """Accumulator threshold of the regular-spike encoder (Tang et al.'s
    ENCODER_REGULAR_VTH), within (0, 1]: the accumulator gains at most 1 a
    tick, so a higher threshold could wait ticks for one spike."""
    surrogate_width: float = within(0, low_open=True, default=1.0)
    """Rectangular pseudo-gradient window |v - v_thr| < width/2, height 1/width (Tang et al.: 1); > 0."""
    critic: list[int] = field(default_factory=lambda: [256, 256])
    """Hidden widths of the ANN (ReLU) critic; [] = the actor's topology (PopSAN's
    PPO code builds both from one ``hidden_size``)."""
    log_std_init: float = within(-20, 5, default=0.0)
    """Within [-20, 5]. Initial log-std of the Gaussian policy: 0 like our other nets (skrl);
    PopSAN's own code starts at -0.5."""


@dataclass
class EnergyConfig:
    """What the deterministic evaluation counts and prices (runners/inference_cost.py).

    The defaults are the usual 45 nm CMOS, 32-bit floating-point figures of
    Horowitz (ISSCC 2014, "Computing's energy problem"): a multiply-accumulate
    (fmult 3.7 pJ + fadd 0.9 pJ) 4.6 pJ, an accumulate (fadd) 0.9 pJ. The
    estimate prices arithmetic only: memory access (weights, membranes,
    activations), which often dominates on real hardware, is not in it.
    """

    count: bool = True
    """Count spikes and synaptic operations during every deterministic
    evaluation (final policy and best checkpoint); False skips the counter."""
    mac_pj: float = within(0, 1000, default=4.6)
    """Energy of one multiply-accumulate in pJ, within [0, 1000] (45 nm fp32: 4.6;
    45 nm int8 about 0.23, Horowitz's 0.2 pJ mult + 0.03 pJ add)."""
    ac_pj: float = within(0, 1000, default=0.9)
    """Energy of one accumulate in pJ, within [0, 1000] (45 nm fp32: 0.9; int8 0.03)."""


@dataclass
class RunSpec:
    """One job: the same (task, net, topology) trained for several seeds at once."""

    task: str = "cartpole"
    """Task name, a key of ``runners.tasks.REGISTRY``."""
    net: str = "ann"
    """Network type: ``runners.tasks.RL_NETS`` (ann | snn | popsan) for the RL tasks,
    ``runners.tasks.TRACKING_NETS`` for tracking."""
    topology: list[int] = field(default_factory=lambda: [64])
    """Hidden widths, e.g. [256, 128, 64]."""
    member_seeds: list[int] = field(default_factory=lambda: [0])
    """The seed of each stacked member, in member order (member m trains with
    ``member_seeds[m]``). Not ``seeds``: that is the sweep's count of seeds per
    cell (``seeds=20``); a dict written before the rename (a ledger's job
    spec, a checkpoint) says ``seeds`` and :meth:`from_dict` still reads it."""
    device: str = "cpu"
    """torch device for networks and (torch) environments."""
    threads: int = within(0, 4096, default=0)
    """torch CPU threads for this process; 0 leaves torch's default."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    snn: SNNConfig = field(default_factory=SNNConfig)
    popsan: PopSANConfig = field(default_factory=PopSANConfig)
    energy: EnergyConfig = field(default_factory=EnergyConfig)
    """Counting and pricing of the evaluated policies' operations."""
    task_options: dict[str, Any] = field(default_factory=dict)
    """Task-specific options, their schema named in the task's registry entry
    (runners/tasks.py): the env's for the RL tasks (e.g. backend, nthread),
    ``TrackingConfig``'s for tracking."""
    checkpoint: str = ""
    """If set, save the trained members' parameters to this torch file."""
    resume: str = ""
    """If set, the path prefix of this job's mid-run checkpoints
    (``PREFIX.uNNNNNN.pt``, runners/resume.py): the job continues from the
    newest one and writes new ones as they fall due; they are removed when it
    finishes. "" = neither."""
    resume_every_min: float = within(0, low_open=True, default=10.0)
    """With ``resume``: a mid-run checkpoint at least every this many minutes
    of training (> 0), so a stop loses at most that much."""
    resume_every_updates: int = within(0, default=0)
    """With ``resume``: also one every this many updates (>= 0; 0 = by time only)."""

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "RunSpec":
        """Build a spec from a plain (possibly nested) dict; unknown keys raise.
        ``seeds``, the old name of ``member_seeds``, is read as it (KeyError if
        both are given)."""
        if LEGACY_SEEDS_KEY in d:
            if "member_seeds" in d:
                raise KeyError(f"both 'member_seeds' and '{LEGACY_SEEDS_KEY}' (its old name) given; "
                               "allowed: one of them")
            d = {("member_seeds" if k == LEGACY_SEEDS_KEY else k): v for k, v in d.items()}
        return dataclass_from_dict(cls, d)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)



NET_SECTIONS: dict[str, tuple[str, ...]] = {
    "ann": ("ppo", "energy"),
    "snn": ("ppo", "snn", "energy"),
    "popsan": ("ppo", "popsan", "energy"),
    "sg": ("snn",), "sg_wide": ("snn",), "lsg": ("snn",), "lsg_fixed": ("snn",),
}
"""The setting sections of :class:`RunSpec` that training each network type
(``RunSpec.net``) reads; the others travel in its spec unread. The ANN builds
no LIF neuron and no population coder, so ``snn.*`` and ``popsan.*`` cannot
change its results; PopSAN has LIF constants of its own (``popsan.*``); the
tracking task runs no PPO (runners/tasks.py, ``Task.sections``). The sweep
uses this so that an extra grid axis over a setting a net does not read does
not retrain that net once per value (docs/networks.md#what-each-net-reads)."""


def net_reads(net: str, key: str) -> bool:
    """Whether training ``net`` reads the setting ``key`` ("snn.surrogate"):
    its section is one :data:`NET_SECTIONS` lists for ``net``. A net not listed
    there (a custom runner's) is taken to read every section."""
    sections = NET_SECTIONS.get(net)
    return sections is None or key.split(".")[0] in sections


LEGACY_SEEDS_KEY = "seeds"
"""What job specs, ledgers and checkpoints written before ``RunSpec.member_seeds``
call it; :meth:`RunSpec.from_dict` accepts it."""


def dataclass_from_dict(cls, d: dict[str, Any], prefix: str = ""):
    """``cls(**d)`` for a dataclass ``cls``, nested config dataclasses built from
    nested dicts; an unknown key raises KeyError naming it (``prefix`` + key)
    and the allowed keys, so a typo in a config is never silently ignored."""
    names = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(d) - set(names))
    if unknown:
        raise KeyError(
            f"unknown key '{prefix}{unknown[0]}'; allowed: {', '.join(sorted(names))}"
        )
    kwargs = {}
    for k, v in d.items():
        sub = _NESTED.get(names[k].type) if isinstance(names[k].type, str) else None
        kwargs[k] = dataclass_from_dict(sub, v, f"{prefix}{k}.") if sub and isinstance(v, dict) else v
    return cls(**kwargs)


_NESTED = {"PPOConfig": PPOConfig, "SNNConfig": SNNConfig, "PopSANConfig": PopSANConfig,
           "EnergyConfig": EnergyConfig}
