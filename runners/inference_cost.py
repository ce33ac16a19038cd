"""What a policy costs to run: spikes, synaptic operations and an energy estimate.

:class:`InferenceCounter` hooks a model (ANN, SNN or PopSAN, K stacked
members) and counts, per member, over the policy steps it is told about
(:meth:`InferenceCounter.step`: in ``PPO.evaluate`` the steps of each
evaluation env's first episode, the ones whose return is scored). Only the
computation that produces an action counts: the critic (a head column, or
PopSAN's own MLP) is not needed to act and is left out. Definitions
(docs/energy.md):

- A *synaptic layer* is an affine map W x + b. Its dense operations per
  presented input are fan_in x fan_out; its effective operations are
  nnz(x) x fan_out (only nonzero inputs cost anything, NeuroBench's rule).
  They are MACs where x is real-valued (an ANN's layers, an SNN's first layer
  fed the scaled observation, PopSAN's decoder fed firing rates) and ACs
  where x is spikes (a weight is added, not multiplied). Biases are not
  counted (NeuroBench neither).
- PopSAN's encoder is counted as 2 MACs per receptive field and presented
  observation ((o - mu)^2 and its scale by 1 / (2 sigma^2)); its exponential
  and every neuron's state update (LIF decay, reset, the encoder's
  accumulator) are not synaptic operations and are not counted.
- A *population* is the output of one hidden layer: spiking neurons (SNN and
  PopSAN hidden layers, PopSAN's encoder and output population) or an ANN's
  ELU units. Firing rate: spikes per neuron per network tick (an SNN runs
  ``snn.ticks`` ticks per action, PopSAN ``popsan.ticks``). Activation
  sparsity (NeuroBench): zero outputs over all outputs, over every
  population, tick and counted step.
- Energy per action: effective MACs x ``mac_pj`` + effective ACs x ``ac_pj``
  (``runners.spec.EnergyConfig``). Arithmetic only: memory access is not in it.

Hooks read tensors the model computes anyway and never change its outputs;
per hidden layer and step counting adds one batched product over the envs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import torch

from .networks import ANN, SNN, MemberModel
from .popsan import PopSAN
from .spec import EnergyConfig

ENCODER_MACS_PER_FIELD = 2
"""PopSAN's receptive field a = exp(-(o - mu)^2 / (2 sigma^2)): the square and
the scale, two multiply-accumulates; the exponential is not counted."""


FULL = -1
"""``Synapses.source`` of a layer that runs in full whatever its input (PopSAN's encoder)."""
OWN = -2
"""``Synapses.source`` of a layer whose input no population emits (the observation, PopSAN's rates)."""


@dataclass
class Synapses:
    """One synaptic layer as counted: ``kind`` mac | ac; ``fan_out`` the outputs
    each nonzero input reaches (an SNN/ANN head: the actor's A, not the critic);
    ``ticks`` its presentations per action; ``source`` the population whose
    outputs are its inputs (their nonzero count is counted once, for both), or
    :data:`OWN` / :data:`FULL`."""

    name: str
    kind: str
    fan_in: int
    fan_out: int
    ticks: int
    source: int


@dataclass
class Population:
    """The outputs of one hidden layer: ``neurons`` units, ``spiking`` or not (ELU)."""

    name: str
    neurons: int
    spiking: bool


class InferenceCounter:
    """Counts one model's operations and spikes per member while attached.

    Use as a context manager around an evaluation; call :meth:`step` before
    every policy forward with the mask of the envs that count, then
    :meth:`summary`::

        with InferenceCounter(model) as counter:
            for ...:
                counter.step(running)      # [K, B] bool
                model(obs, state)          # obs [K, B, obs_dim]
        counter.summary(EnergyConfig())    # one dict per member

    Per step and hook it costs one batched product over the envs: dense
    operations follow from the structure and the counted actions, and a
    layer fed by a population reads that population's counts.
    """

    def __init__(self, model: MemberModel):
        self.model = model
        k = model.members
        if isinstance(model, PopSAN):
            self.ticks, self._wire = model.cfg.ticks, self._wire_popsan
        elif isinstance(model, SNN):
            self.ticks, self._wire = model.cfg.ticks, self._wire_snn
        elif isinstance(model, ANN):
            self.ticks, self._wire = 1, self._wire_ann
        else:
            raise TypeError(f"no operation count for {type(model).__name__}; allowed: ANN, SNN, PopSAN")
        self.synapses: list[Synapses] = []
        self.populations: list[Population] = []
        self._handles: list = []
        self._wire(register=False)   # declares the layers and populations
        dev = next(model.parameters()).device
        f64 = dict(dtype=torch.float64, device=dev)
        # Nonzero inputs per input unit [K, fan_in] of the layers with inputs of their own.
        self.inputs = {i: torch.zeros(k, s.fan_in, **f64) for i, s in enumerate(self.synapses) if s.source == OWN}
        self.fired = [torch.zeros(k, p.neurons, **f64) for p in self.populations]   # [K, n] nonzero outputs
        self.actions = torch.zeros(k, **f64)                          # [K] counted policy steps
        self._mask: torch.Tensor | None = None                        # [K, 1, B] float32, 1 = counted
        self._lif_calls = 0

    # -- wiring ------------------------------------------------------------
    def _add(self, module, kind: str, fn) -> None:
        hook = module.register_forward_pre_hook if kind == "pre" else module.register_forward_hook
        self._handles.append(hook(fn))

    def _wire_ann(self, register: bool) -> None:
        m = self.model
        sizes = [m.obs_dim, *m.topology, m.act_dim]
        if not register:
            names = [f"trunk.{i}" for i in range(len(m.topology))] + ["actor"]
            self.synapses = [Synapses(name, "mac", a, b, 1, OWN if i == 0 else i - 1)
                             for i, (name, a, b) in enumerate(zip(names, sizes, sizes[1:]))]
            self.populations = [Population(f"trunk.{i}", w, False) for i, w in enumerate(m.topology)]
            return
        self._add(m.trunk[0], "pre", lambda mod, args: self._count_input(0, args[0]))
        for i, layer in enumerate(m.trunk):
            # ELU(y) = 0 exactly where y = 0, so the affine output's zeros are the
            # activation's (read here, before ELU overwrites it in place).
            self._add(layer, "post", lambda mod, args, out, i=i: self._fire(i, out))

    def _wire_snn(self, register: bool) -> None:
        m = self.model
        sizes = [m.obs_dim, *m.topology, m.act_dim]
        n = len(m.topology)
        if not register:
            names = [f"trunk.{i}" for i in range(n)] + ["actor"]
            self.synapses = [Synapses(name, "mac" if i == 0 else "ac", a, b, self.ticks, OWN if i == 0 else i - 1)
                             for i, (name, a, b) in enumerate(zip(names, sizes, sizes[1:]))]
            self.populations = [Population(f"trunk.{i}", w, True) for i, w in enumerate(m.topology)]
            return
        self._add(m.trunk[0], "pre", lambda mod, args: self._count_input(0, args[0]))

        def spikes(mod, args, out):
            # One LIF module serves every hidden layer, called in layer order each tick.
            self._fire(self._lif_calls % n, out[0], binary=True)
            self._lif_calls += 1
        self._add(m.lif, "post", spikes)

    def _wire_popsan(self, register: bool) -> None:
        m = self.model
        c, t = m.cfg, m.cfg.ticks
        sizes = [m.obs_dim * c.pop_size, *m.topology, m.act_dim * c.out_pop]
        layers = [*m.trunk, m.actor]
        if not register:
            # Populations: 0 the encoder, 1.. the hidden layers, last the output population;
            # connection layer j is fed by population j.
            self.synapses = [Synapses("encoder", "mac", 1, ENCODER_MACS_PER_FIELD * sizes[0], 1, FULL)]
            self.synapses += [Synapses(f"trunk.{j}" if j < len(m.trunk) else "actor", "ac", a, b, t, j)
                              for j, (a, b) in enumerate(zip(sizes, sizes[1:]))]
            self.synapses.append(Synapses("decoder", "mac", sizes[-1], 1, 1, OWN))
            self.populations = [Population("encoder", sizes[0], True)]
            self.populations += [Population(f"trunk.{i}", w, True) for i, w in enumerate(m.topology)]
            self.populations.append(Population("actor", sizes[-1], True))
            return
        # out: [K, T, B, obs_dim * pop_size] spikes
        self._add(m.encoder, "post", lambda mod, args, out: self._fire(0, out, ticked=True, binary=True))
        for j, layer in enumerate(layers[1:], start=1):
            # Layer j's input, [K, T*B, n] (ticks outer), is population j's spikes.
            self._add(layer, "pre", lambda mod, args, j=j: self._fire(j, args[0], ticked=True, binary=True))

        def decoder(mod, args):
            rates = args[0]   # [K, B, A * out_pop]: spikes over T ticks / T
            self._fire(len(layers), torch.round(rates * t), counts=True)
            self._count_input(len(self.synapses) - 1, rates)
        self._add(m.decoder, "pre", decoder)

    def __enter__(self) -> "InferenceCounter":
        self._wire(register=True)
        # The counts come from hooks on the layer modules, which the one-kernel
        # path (ppo.fused_layer) never calls; while counting, the model takes
        # the module path, the same function to float32 rounding.
        self._fused = getattr(self.model, "fused_layer", False)
        if self._fused:
            self.model.fused_layer = False
        return self

    def __exit__(self, *exc) -> None:
        for h in self._handles:
            h.remove()
        self._handles.clear()
        if self._fused:
            self.model.fused_layer = True

    # -- counting ----------------------------------------------------------
    def step(self, running: torch.Tensor) -> None:
        """Before a policy forward: running [K, B] (bool) marks the envs whose step counts."""
        self._mask = running.to(torch.float32).unsqueeze(1)
        self.actions += running.sum(1)
        self._lif_calls = 0

    def _per_unit(self, x: torch.Tensor, ticked: bool, binary: bool) -> torch.Tensor:
        """Per unit, its nonzero entries (``binary``: its values, 0/1 or counts)
        summed over the counted envs and ticks: [K, n] float32. x: [K, B, n], or
        with ``ticked`` [K, T*B, n] (ticks outer) or [K, T, B, n]."""
        k, _, b = self._mask.shape
        v = x if binary else (x != 0)
        if ticked:
            v = v.unflatten(1, (-1, b)) if v.dim() == 3 else v
            v = v.transpose(1, 2).flatten(2)                                 # [K, B, T*n]
        v = v.to(torch.float32)
        # One batched product over the envs; float32 sums of at most T*B small
        # integers per step are exact.
        per = torch.bmm(self._mask, v).squeeze(1)                           # [K, T*n]
        return per.view(k, -1, x.shape[-1]).sum(1) if ticked else per

    def _count_input(self, idx: int, x: torch.Tensor) -> None:
        """Layer ``idx`` (with inputs of its own) receives x [K, B, fan_in]."""
        if self._mask is not None:
            self.inputs[idx] += self._per_unit(x, False, False)

    def _fire(self, idx: int, x: torch.Tensor, ticked: bool = False, binary: bool = False,
              counts: bool = False) -> None:
        """Population ``idx`` emitted x: outputs (nonzero = fired; ``binary``:
        spikes, 0/1 already), or with ``counts`` spike counts."""
        if self._mask is not None:
            self.fired[idx] += self._per_unit(x, ticked, binary or counts)

    def _ops(self, k: int, idx: int) -> tuple[float, float]:
        """(dense, effective) operations of layer ``idx`` for member k, in total."""
        s, a = self.synapses[idx], float(self.actions[k])
        dense = a * s.ticks * s.fan_in * s.fan_out
        if s.source == FULL:
            return dense, dense
        nonzero = self.inputs[idx][k] if s.source == OWN else self.fired[s.source][k]
        return dense, float(nonzero.sum()) * s.fan_out

    # -- results -----------------------------------------------------------
    def summary(self, energy: EnergyConfig | None = None) -> list[dict[str, Any] | None]:
        """One dict per member (None where no step was counted); numbers per action.

        Keys: actions, ticks, dense_ops, effective_macs, effective_acs,
        energy_pj, mac_pj, ac_pj, activation_sparsity, and over the spiking
        populations (None for an ANN) firing_rate, silent_share and
        spikes_per_action; ``layers``: per synaptic layer name, kind, dense,
        effective; ``populations``: per population name, neurons, spiking,
        firing_rate (the mean over its neurons), rate_std (their spread),
        rate_max and silent_share (neurons that never fired).
        """
        energy = energy or EnergyConfig()
        out: list[dict[str, Any] | None] = []
        for k in range(self.model.members):
            a = float(self.actions[k])
            if a == 0:
                out.append(None)
                continue
            ops = [self._ops(k, i) for i in range(len(self.synapses))]
            layers = [{"name": s.name, "kind": s.kind, "dense": dense / a, "effective": eff / a}
                      for s, (dense, eff) in zip(self.synapses, ops)]
            macs = sum((layer["effective"] for layer in layers if layer["kind"] == "mac"), 0.0)
            acs = sum((layer["effective"] for layer in layers if layer["kind"] == "ac"), 0.0)
            pops, outputs, slots = [], [], []   # per population: nonzero outputs, output slots
            for p, fired in zip(self.populations, self.fired):
                per_unit = a * (self.ticks if p.spiking else 1)
                # ELU units: the share of steps with a nonzero output, so that sparsity reads alike.
                rate = fired[k] / per_unit
                pops.append({"name": p.name, "neurons": p.neurons, "spiking": p.spiking,
                             "firing_rate": float(rate.mean()), "rate_std": float(rate.std(correction=0)),
                             "rate_max": float(rate.max()),
                             "silent_share": float((fired[k] == 0).double().mean())})
                outputs.append(float(fired[k].sum()))
                slots.append(p.neurons * per_unit)
            spiking = [i for i, p in enumerate(self.populations) if p.spiking]
            spikes = sum(outputs[i] for i in spiking)
            neurons = sum(self.populations[i].neurons for i in spiking)
            row = {
                "actions": int(a), "ticks": self.ticks,
                "dense_ops": sum(layer["dense"] for layer in layers),
                "effective_macs": macs, "effective_acs": acs,
                "energy_pj": macs * energy.mac_pj + acs * energy.ac_pj,
                "mac_pj": energy.mac_pj, "ac_pj": energy.ac_pj,
                "activation_sparsity": 1.0 - sum(outputs) / sum(slots) if slots else None,
                "firing_rate": spikes / (neurons * a * self.ticks) if spiking else None,
                "silent_share": (sum(pops[i]["silent_share"] * pops[i]["neurons"] for i in spiking) / neurons
                                 if spiking else None),
                "spikes_per_action": spikes / a if spiking else None,
                "layers": layers,
                "populations": pops,
            }
            out.append({key: (None if isinstance(v, float) and not math.isfinite(v) else v)
                        for key, v in row.items()})
        return out
