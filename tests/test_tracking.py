"""The tracking task (runners/tracking.py): dataset, SG/LSG networks, trainer."""
from __future__ import annotations

import math

import pytest
import torch

from runners import run_group
from runners import tracking
from runners.rng import member_generators
from runners.networks import LIF
from runners.spec import RunSpec, SNNConfig
from runners.tracking import (TrackingConfig, TrackingSNN, build_tracking_model, lsg_width, make_dataset,
                              make_signals)

torch.set_num_threads(1)

RECORD_KEYS = {"seed", "status", "reason", "eval_return", "eval_return_best", "eval_loss", "train_seconds", "eval_seconds",
               "n_params", "device", "metrics", "curve"}
TINY = {"train_signals": 32, "val_signals": 16, "samples": 60, "batch_size": 8, "epochs": 3}


def tiny_spec(net="sg", seeds=(0,), topology=(8,), **opts) -> dict:
    return {"task": "tracking", "net": net, "topology": list(topology), "member_seeds": list(seeds),
            "task_options": {**TINY, **opts}}


def model(net="sg", seeds=(0,), topology=(8,)) -> TrackingSNN:
    return build_tracking_model(RunSpec.from_dict(tiny_spec(net, seeds, topology)), TrackingConfig())


# --- dataset -------------------------------------------------------------------

def test_signals_shape_ranges_and_formula():
    g, = member_generators([0], "cpu", salt=5)
    s, p = make_signals(40, 2000, g)
    assert s.shape == (40, 2000) and s.dtype == torch.float32
    assert all(p[k].shape == (40, 16) for k in ("A", "f", "phi"))
    assert 0 <= p["A"].min() and p["A"].max() <= 1
    assert 0 <= p["f"].min() and p["f"].max() <= 2 and p["f"].max() > 1.5  # the whole [0, 2] is used
    assert 0 <= p["phi"].min() and p["phi"].max() <= math.pi
    # Signal 3 at sample k = 1234 (t = 12.34 s), summed by hand.
    t = 1234 * 0.01
    want = sum(p["A"][3, i] * math.sin(p["f"][3, i] * t + p["phi"][3, i]) for i in range(16))
    assert s[3, 1234].item() == pytest.approx(float(want), abs=1e-5)


def test_dataset_default_sizes_and_seeding():
    train, val = make_dataset(TrackingConfig())
    assert train.shape == (512, 2000) and val.shape == (512, 2000)
    assert not torch.equal(train, val)
    again, _ = make_dataset(TrackingConfig())
    assert torch.equal(train, again)
    other, _ = make_dataset(TrackingConfig(data_seed=1))
    assert not torch.allclose(train, other)
    # Resizing the training set leaves the validation set as it was.
    _, val_small_train = make_dataset(TrackingConfig(train_signals=8))
    assert torch.equal(val, val_small_train)


def test_unknown_option_raises():
    with pytest.raises(KeyError, match="task_options.epoch"):
        TrackingConfig.from_dict({"epoch": 3})


# --- networks ------------------------------------------------------------------

def test_n_params_counts_weights_biases_and_decays():
    # [8]: 1x8 + 8 (hidden) + 8x1 + 1 (readout) = 25; LSG adds one decay per layer (hidden + readout).
    assert model("sg").n_params() == 25
    assert model("lsg").n_params() == 27
    assert model("lsg", topology=(4, 4)).n_params() == (4 + 4) + (16 + 4) + (4 + 1) + 3


def test_layer_major_equals_stepping_through_time():
    """The layer-major forward is the same arithmetic as stepping the whole network per sample."""
    m = model("lsg", seeds=(0, 1), topology=(6, 5))
    x = torch.randn(2, 30, 4)  # [K, W, B]
    y, state = m(x, m.initial_state(4, "cpu"))
    lifs = m.lifs()
    vs = m.initial_state(4, "cpu")
    ref = []
    for t in range(30):
        z = x[:, t, :, None]
        for i, layer in enumerate([*m.hidden, m.readout]):
            z, vs[i] = lifs[i](layer(z), vs[i])
        ref.append(z[..., 0])
    torch.testing.assert_close(y, torch.stack(ref, 1), rtol=1e-6, atol=1e-6)
    for a, b in zip(state, vs):
        torch.testing.assert_close(a, b, rtol=1e-6, atol=1e-6)


def test_windows_carry_state():
    """Two windows with the state carried give the whole-signal forward (truncated BPTT's forward)."""
    m = model("sg", topology=(8, 8))
    x = torch.randn(1, 50, 3)
    whole, _ = m(x, m.initial_state(3, "cpu"))
    first, state = m(x[:, :20], m.initial_state(3, "cpu"))
    second, _ = m(x[:, 20:], state)
    torch.testing.assert_close(torch.cat([first, second], 1), whole)


def test_sg_uses_the_fixed_surrogate_of_spec_snn():
    lifs = model("sg", topology=(4, 4)).lifs()
    assert [lif.spiking for lif in lifs] == [True, True, False]
    assert all(lif.cfg.decay == 0.2 and lif.cfg.width == 0.5 for lif in lifs)


def test_lsg_decay_in_unit_interval_gets_gradient_and_width_follows():
    m = model("lsg", seeds=(0, 1), topology=(8, 8))
    beta = m.decays()
    assert beta.shape == (2, 3)
    torch.testing.assert_close(beta, torch.full((2, 3), 0.2))
    x = 2 * torch.randn(2, 40, 4)
    y, _ = m(x, m.initial_state(4, "cpu"))
    ((y - x) ** 2).mean().backward()
    g = m.decay_logit.grad
    assert g is not None and torch.isfinite(g).all() and (g.abs() > 0).all()

    with torch.no_grad():
        m.decay_logit.copy_(torch.tensor([[-30.0, 0.0, 3.0], [1.0, -1.0, 8.0]]))
    beta = m.decays()
    assert ((beta > 0) & (beta < 1)).all()
    lifs = m.lifs()
    for i in range(2):  # hidden layers: decay and tied width, per member
        assert lifs[i].cfg.decay.shape == (2, 1, 1)
        torch.testing.assert_close(lifs[i].cfg.decay.flatten(), beta[:, i])
        torch.testing.assert_close(lifs[i].cfg.width.flatten(), 2 * 0.5 * torch.sqrt(1 + beta[:, i] ** 2))
    torch.testing.assert_close(lifs[2].cfg.decay.flatten(), beta[:, 2])
    assert lsg_width(torch.tensor(0.2), 0.5).item() == pytest.approx(math.sqrt(1.04))


def test_lsg_readout_decay_can_stay_fixed():
    spec = RunSpec.from_dict(tiny_spec("lsg", learn_readout_decay=False))
    m = build_tracking_model(spec, TrackingConfig.from_dict(spec.task_options))
    assert m.decays().shape == (1, 1)
    assert m.lifs()[-1].cfg.decay == 0.2


def test_lsg_needs_the_rectangular_surrogate_and_a_decay_in_the_unit_interval():
    gens = member_generators([0], "cpu", 2)
    with pytest.raises(ValueError, match="rectangular"):
        TrackingSNN(1, [4], gens, SNNConfig(surrogate="sigmoid"), learnable_decay=True)
    with pytest.raises(ValueError, match="snn.decay"):
        TrackingSNN(1, [4], gens, SNNConfig(decay=0.0), learnable_decay=True)
    assert TrackingSNN(1, [4], gens, SNNConfig(decay=0.7), learnable_decay=True).decays().flatten().tolist() == \
        pytest.approx([0.7, 0.7])


# --- trainer -------------------------------------------------------------------

def test_record_shape_and_on_update():
    rows = []
    recs = run_group(tiny_spec("lsg", seeds=(0, 1)), on_update=lambda e, row: rows.append((e, row)))
    assert [e for e, _ in rows] == [1, 2, 3]
    assert all(len(row["val_loss"]) == 2 and row["epoch"] == [e, e] for e, row in rows)
    for k, r in enumerate(recs):
        assert set(r) == RECORD_KEYS
        assert r["status"] == "ok" and r["reason"] is None and r["eval_return"] is None
        assert r["eval_loss"] == r["curve"]["val_loss"][-1] == rows[-1][1]["val_loss"][k]
        assert set(r["curve"]) == {"epoch", "train_loss", "val_loss"} and r["curve"]["epoch"] == [1, 2, 3]
        assert r["n_params"] == 27 and r["device"] == "cpu" and r["train_seconds"] > 0
        assert 0 < r["metrics"]["decay_0"] < 1
        # the predict-0 level Fig. 7 draws: the mean square of the validation signals
        from runners.tracking import make_dataset
        val = make_dataset(TrackingConfig.from_dict(tiny_spec("lsg")["task_options"]))[1]
        assert r["metrics"]["zero_prediction_loss"] == pytest.approx(float(val.double().square().mean()))


@pytest.mark.parametrize("net", ["sg", "lsg"])
def test_tiny_network_learns(net):
    curve = run_group(RunSpec.from_dict(tiny_spec(net, topology=(16,), epochs=4, learning_rate=1e-2)))[0]["curve"]
    assert curve["val_loss"][-1] < 0.7 * curve["val_loss"][0]


@pytest.mark.parametrize("window", [0, 25])
def test_member_of_a_group_equals_a_single_run(window):
    pair = run_group(RunSpec.from_dict(tiny_spec("lsg", seeds=(3, 5), window=window)))
    alone = run_group(RunSpec.from_dict(tiny_spec("lsg", seeds=(5,), window=window)))
    assert pair[1]["curve"]["val_loss"] == pytest.approx(alone[0]["curve"]["val_loss"], rel=1e-6)
    assert pair[1]["curve"]["train_loss"] == pytest.approx(alone[0]["curve"]["train_loss"], rel=1e-6)
    assert pair[0]["curve"]["val_loss"] != pytest.approx(pair[1]["curve"]["val_loss"], rel=1e-6)


def test_truncated_window_takes_more_steps():
    whole = run_group(RunSpec.from_dict(tiny_spec(learning_rate=1e-2)))[0]["curve"]["val_loss"]
    windowed = run_group(RunSpec.from_dict(tiny_spec(learning_rate=1e-2, window=20)))[0]["curve"]["val_loss"]
    assert windowed != pytest.approx(whole)


def test_diverged_member_is_isolated(monkeypatch):
    """A member whose loss turns non-finite is marked diverged; the other trains on unaffected."""
    mse = tracking.member_mse

    def poisoned(pred, target):
        loss = mse(pred, target)
        if torch.is_grad_enabled():  # training only: member 0's second minibatch
            poisoned.calls += 1
            if poisoned.calls == 2:
                return loss * torch.tensor([math.nan, 1.0])
        return loss

    poisoned.calls = 0
    monkeypatch.setattr(tracking, "member_mse", poisoned)
    bad, good = run_group(RunSpec.from_dict(tiny_spec(seeds=(0, 1))))
    monkeypatch.setattr(tracking, "member_mse", mse)
    alone = run_group(RunSpec.from_dict(tiny_spec(seeds=(1,))))[0]
    assert bad["status"] == "diverged" and "training loss in epoch 1" in bad["reason"] and bad["eval_loss"] is None
    assert good["status"] == "ok"
    assert good["curve"]["val_loss"] == pytest.approx(alone["curve"]["val_loss"], rel=1e-6)


def test_tracking_grid_job_runs_end_to_end():
    """The sweep's tracking_grid composes into job specs this runner accepts."""
    from sweep.config import load
    from sweep.plan import expand

    cfg = load(["+experiment=tracking_grid", "seeds=2", "seeds_per_job=2", "task.options.train_signals=16",
                "task.options.val_signals=8", "task.options.samples=30", "task.options.epochs=1"])
    TrackingConfig.from_dict(load(["+experiment=tracking_grid"]).task.options)  # the full-size options parse
    job = next(j for j in expand(cfg) if j.net == "lsg" and j.topology == (2, 2))
    recs = run_group(job.spec)
    assert [r["seed"] for r in recs] == [0, 1] and all(r["status"] == "ok" for r in recs)


def test_recompute_chunk_gives_the_same_gradients():
    """Gradient checkpointing over time changes memory, not the arithmetic."""
    grads = []
    for chunk in (0, 7):
        m = model("lsg", seeds=(0, 1), topology=(6, 5))
        x = 2 * torch.randn(2, 30, 4, generator=torch.Generator().manual_seed(0))
        y, state = m(x, m.initial_state(4, "cpu"), recompute_chunk=chunk)
        (((y - x) ** 2).mean() + sum(v.sum() for v in state)).backward()
        grads.append([p.grad.clone() for p in m.parameters()])
    for a, b in zip(*grads):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)


def test_the_four_arms_differ_in_one_thing_each():
    """sg -> sg_wide: only the width (LSG's starting width 2 v_thr sqrt(1 + 0.2^2));
    sg_wide -> lsg_fixed: only learnable decays; lsg_fixed -> lsg: only the width following them."""
    start = 2 * 0.5 * (1 + 0.2 ** 2) ** 0.5
    arms = {net: model(net, seeds=(0, 1)) for net in ("sg", "sg_wide", "lsg", "lsg_fixed")}
    assert arms["sg"].lifs()[0].cfg.width == 0.5
    assert arms["sg_wide"].lifs()[0].cfg.width == pytest.approx(start)
    assert arms["sg"].decay_logit is None and arms["sg_wide"].decay_logit is None
    assert arms["sg_wide"].widths() is None
    for net in ("lsg", "lsg_fixed"):
        assert arms[net].decay_logit is not None and arms[net].decay_logit.requires_grad
        torch.testing.assert_close(arms[net].widths(), torch.full((2, 1), start))
    # the same initial weights in every arm: the arms differ in the neuron, not the draw
    for net in ("sg_wide", "lsg", "lsg_fixed"):
        torch.testing.assert_close(arms[net].hidden[0].weight, arms["sg"].hidden[0].weight)
    # move the decays: lsg's width follows, lsg_fixed's stays
    for net in ("lsg", "lsg_fixed"):
        with torch.no_grad():
            arms[net].decay_logit.fill_(0.0)  # beta = 0.5
    torch.testing.assert_close(arms["lsg"].widths(), torch.full((2, 1), 2 * 0.5 * (1 + 0.25) ** 0.5))
    torch.testing.assert_close(arms["lsg_fixed"].widths(), torch.full((2, 1), start))


def test_learned_decay_and_width_are_recorded_per_layer():
    """The report's table of what LSG learned reads decay_i / width_i from each run's metrics."""
    rec = run_group(RunSpec.from_dict(tiny_spec("lsg_fixed", topology=(4, 3), epochs=1)))[0]
    m = rec["metrics"]
    assert {"decay_0", "decay_1", "decay_2", "width_0", "width_1"} <= set(m)
    assert m["width_0"] == pytest.approx(2 * 0.5 * (1 + 0.2 ** 2) ** 0.5)
