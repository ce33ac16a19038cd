"""The inference-cost counter (runners/inference_cost.py): two-layer toys counted
by hand, PopSAN's structure, and end to end: a run's ledger record, the
re-evaluated checkpoint and the unchanged returns."""
from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest
import torch

from runners import PPOConfig, RunSpec, run_group
from runners.inference_cost import InferenceCounter
from runners.models import build_model
from runners.spec import EnergyConfig, PopSANConfig, SNNConfig, check_ranges


def _toy(net: str):
    """A two-layer net (obs 2 -> 3 hidden -> 1 action), one member, by hand:
    hidden unit j sees observation j (unit 2 sees nothing), the actor sums them."""
    model = build_model(net, 1, 2, 1, [3], [torch.Generator().manual_seed(0)],
                        SNNConfig(decay=0.2, threshold=0.5, reset="hard"))
    with torch.no_grad():
        for p in model.parameters():
            p.zero_()
        model.trunk[0].weight[0] = torch.tensor([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
        model.actor.weight[0] = torch.ones(3, 1)
    return model


def _run(model, obs_steps: list[list[list[float]]], running: list[list[bool]]):
    """Steps of obs [B, 2] for member 0, with the per-step mask [B]."""
    with torch.no_grad(), InferenceCounter(model) as counter:
        state = model.initial_state(len(obs_steps[0]), "cpu")
        for obs, run in zip(obs_steps, running):
            counter.step(torch.tensor([run]))
            _, _, state = model(torch.tensor([obs]), state)
    return counter.summary(EnergyConfig(mac_pj=4.6, ac_pj=0.9))[0]


@pytest.mark.parametrize("fused", [False, True])
def test_snn_toy_counted_by_hand(fused):
    # env 0 runs 3 steps; env 1 counts only its first step (its episode ended),
    # and its later, large observations must not count. A model trained with
    # ppo.fused_layer (whose kernel calls no layer module) counts the same.
    obs = [[[1.0, 0.0], [1.0, 1.0]], [[0.0, 0.7], [5.0, 5.0]], [[0.3, 0.3], [5.0, 5.0]]]
    running = [[True, True], [True, False], [True, False]]
    model = _toy("snn")
    model.fused_layer = fused
    c = _run(model, obs, running)
    assert model.fused_layer is fused
    # Spikes (hard reset, decay 0.2, threshold 0.5), env 0: [1,0,0], [0,1,0]
    # (unit 0 was reset), [0,0,0] (0.3 each, below threshold); env 1: [1,1,0].
    assert c["actions"] == 4
    # First layer, real-valued observations -> MACs: nonzero inputs x fan-out 3:
    # env 0: 1, 1, 2 nonzero; env 1: 2 -> 6 nonzero x 3 = 18 MACs over 4 actions.
    first, actor = c["layers"]
    assert (first["kind"], first["dense"], first["effective"]) == ("mac", 6.0, 18 / 4)
    # Actor, spikes in -> ACs: spikes 1 + 1 + 0 + 2 = 4, fan-out 1.
    assert (actor["kind"], actor["dense"], actor["effective"]) == ("ac", 3.0, 4 / 4)
    assert c["effective_macs"] == 4.5 and c["effective_acs"] == 1.0 and c["dense_ops"] == 9.0
    assert c["energy_pj"] == pytest.approx(4.5 * 4.6 + 1.0 * 0.9)
    # 4 spikes over 3 neurons x 4 actions; unit 2 never fires.
    assert c["firing_rate"] == pytest.approx(4 / 12) and c["spikes_per_action"] == 1.0
    assert c["silent_share"] == pytest.approx(1 / 3)
    assert c["activation_sparsity"] == pytest.approx(1 - 4 / 12)
    (pop,) = c["populations"]
    rates = torch.tensor([2 / 4, 2 / 4, 0.0])  # per unit: spikes / actions
    assert pop["firing_rate"] == pytest.approx(float(rates.mean()))
    assert pop["rate_std"] == pytest.approx(float(rates.std(correction=0)))
    assert pop["rate_max"] == 0.5 and pop["silent_share"] == pytest.approx(1 / 3)


def test_snn_ticks_multiply_the_counts_per_action():
    model = _toy("snn")
    model.cfg.ticks = 2
    c = _run(model, [[[1.0, 0.0]]], [[True]])
    # Tick 1: v = [1,0,0] -> spike; tick 2: reset, v = [1,0,0] -> spike again.
    assert c["ticks"] == 2 and c["layers"][0]["effective"] == 2 * 3 and c["layers"][1]["effective"] == 2
    assert c["firing_rate"] == pytest.approx(2 / (3 * 2))


def test_ann_toy_counted_by_hand():
    c = _run(_toy("ann"), [[[1.0, 0.0]], [[2.0, -1.0]]], [[True], [True]])
    # Nonzero inputs: obs 1 then 2 (x3 outputs); ELU outputs: [1,0,0] then [2, elu(-1), 0] -> 1, 2 (x1 output).
    assert [layer["kind"] for layer in c["layers"]] == ["mac", "mac"]
    assert c["layers"][0]["effective"] == (1 + 2) * 3 / 2 and c["layers"][1]["effective"] == (1 + 2) / 2
    assert c["effective_acs"] == 0.0 and c["effective_macs"] == 6.0 and c["dense_ops"] == 9.0
    assert c["activation_sparsity"] == pytest.approx(1 - 3 / 6)
    assert c["firing_rate"] is None and c["silent_share"] is None   # no spiking layer
    assert c["populations"][0]["silent_share"] == pytest.approx(1 / 3)


def test_a_member_without_counted_steps_has_no_summary():
    model = build_model("ann", 2, 2, 1, [3], [torch.Generator().manual_seed(s) for s in (0, 1)])
    with torch.no_grad(), InferenceCounter(model) as counter:
        counter.step(torch.tensor([[True], [False]]))
        model(torch.ones(2, 1, 2), model.initial_state(1, "cpu"))
    first, second = counter.summary()
    assert first["actions"] == 1 and second is None


def test_popsan_dense_operations_follow_its_structure():
    cfg = PopSANConfig(pop_size=4, out_pop=3, ticks=5, critic=[7])
    obs_dim, act, top = 3, 2, [6, 5]
    model = build_model("popsan", 1, obs_dim, act, top, [torch.Generator().manual_seed(0)], popsan=cfg)
    with torch.no_grad(), InferenceCounter(model) as counter:
        counter.step(torch.ones(1, 4, dtype=torch.bool))
        model(torch.randn(1, 4, obs_dim), model.initial_state(4, "cpu"))
    c = counter.summary()[0]
    enc, hidden = obs_dim * cfg.pop_size, [obs_dim * cfg.pop_size, *top, act * cfg.out_pop]
    synaptic = cfg.ticks * sum(a * b for a, b in zip(hidden, hidden[1:]))
    # encoder (2 MACs per field) + T ticks of the LIF layers + the decoder; no critic.
    assert c["dense_ops"] == 2 * enc + synaptic + act * cfg.out_pop
    assert [layer["name"] for layer in c["layers"]] == ["encoder", "trunk.0", "trunk.1", "actor", "decoder"]
    assert [layer["kind"] for layer in c["layers"]] == ["mac", "ac", "ac", "ac", "mac"]
    assert c["ticks"] == 5 and 0 <= c["firing_rate"] <= 1
    assert c["effective_acs"] <= synaptic and c["effective_macs"] <= 2 * enc + act * cfg.out_pop


def test_counting_leaves_the_outputs_unchanged():
    for net in ("ann", "snn", "popsan"):
        model = build_model(net, 2, 4, 2, [8], [torch.Generator().manual_seed(s) for s in (0, 1)],
                            SNNConfig(threshold=0.1), PopSANConfig(critic=[4]))
        obs = torch.randn(3, 2, 5, 4)
        with torch.no_grad():
            state = model.initial_state(5, "cpu")
            plain = []
            for o in obs:
                mean, _, state = model(o, state)
                plain.append(mean)
            state = model.initial_state(5, "cpu")
            with InferenceCounter(model) as counter:
                for o, want in zip(obs, plain):
                    counter.step(torch.ones(2, 5, dtype=torch.bool))
                    mean, _, state = model(o, state)
                    assert torch.equal(mean, want), net
        assert not model.trunk[0]._forward_pre_hooks, "hooks are removed on exit"


def test_energy_constants_have_ranges():
    with pytest.raises(ValueError, match="energy.mac_pj"):
        check_ranges(RunSpec(energy=EnergyConfig(mac_pj=-1.0)))


def test_a_run_records_its_cost_and_the_checkpoint_repeats_it(tmp_path):
    """The ledger's metrics.cost / cost_best; python -m runners evaluate prints the same."""
    from runners.rl import measure_checkpoint

    path = str(tmp_path / "policy.pt")
    ppo = PPOConfig(envs=16, rollouts=8, updates=4, learning_epochs=1, checkpoint_interval=16, write_interval=8)
    spec = RunSpec(task="cartpole", net="snn", topology=[8], member_seeds=[0, 1], ppo=ppo, checkpoint=path)
    recs = run_group(spec)
    for r in recs:
        cost = r["metrics"]["cost"]
        assert cost["actions"] > 0 and cost["dense_ops"] == 4 * 8 + 8 * 1   # cartpole: 4 obs, 1 action
        assert cost["energy_pj"] == pytest.approx(cost["effective_macs"] * 4.6 + cost["effective_acs"] * 0.9)
        assert r["metrics"]["cost_best"]["actions"] > 0
        json.dumps(r["metrics"], allow_nan=False)   # the ledger stores JSON without NaN
    returns, costs = measure_checkpoint(path)
    assert returns == [r["eval_return"] for r in recs]
    assert costs == [r["metrics"]["cost"] for r in recs]
    out = subprocess.run([sys.executable, "-m", "runners", "evaluate", f"checkpoint={path}", "which=best"],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    printed = json.loads(out.stdout.strip().splitlines()[-1])
    assert printed["cost"] == [r["metrics"]["cost_best"] for r in recs]
    assert printed["eval_return"] == [r["eval_return_best"] for r in recs]
    off = run_group(RunSpec(task="cartpole", net="ann", topology=[4], member_seeds=[0],
                            ppo=PPOConfig(envs=4, rollouts=4, updates=1, checkpoint_interval=0),
                            energy=EnergyConfig(count=False)))
    assert off[0]["metrics"]["cost"] is None and math.isfinite(off[0]["eval_return"])
