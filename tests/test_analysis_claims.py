"""The claim table (analysis/claims.py) on grids built to make each claim
plainly true or plainly false."""
from __future__ import annotations

import numpy as np
import yaml

from analysis import claims
from analysis.load import load

try:
    from .test_analysis_ledger import synthetic_grid, write_ledger
except ImportError:
    from test_analysis_ledger import synthetic_grid, write_ledger

from pathlib import Path

TOPOLOGIES = [tuple(t) for t in yaml.safe_load((Path(__file__).parents[1] / "conf/grid/paper.yaml").read_text())["topologies"]]


def _runs(tmp_path, score):
    rows = synthetic_grid("cartpole", topologies=TOPOLOGIES, updates=2)
    rng = np.random.default_rng(0)
    for r in rows:
        r["score"] = score(r["net"], len(r["topology"]), r["topology"][0], rng)
    return load(write_ledger(tmp_path, rows)).runs


def _verdicts(table):
    return dict(zip(table["claim"], table["verdict"]))


def test_claims_that_hold_by_construction_are_reproduced(tmp_path):
    def score(net, layers, width, rng):
        if net == "ann":  # wide spread, best deep, worse past 128
            return (480 if layers == 4 else 300) - (150 if width > 128 else 0) + rng.uniform(-100, 100)
        # SNN: tight, best at 1 layer, deep ones worse outside 64-512
        bad = layers > 1 and (width < 64 or width > 512)
        return (495 if layers == 1 else 470) - (100 if bad else 0) + rng.uniform(-2, 2)

    v = _verdicts(claims.claims_table(_runs(tmp_path, score), reps=300))
    assert v["ANNs spread more than SNNs for [64]*1 and above"] == "reproduced"
    assert v["Best ANN has 2 or 4 layers"] == "reproduced"
    assert v["Best SNN has 1 layer"] == "reproduced"
    assert v["ANN performance drops past 128 neurons per layer"] == "reproduced"
    assert v["2- and 4-layer SNNs degrade below 64 neurons per layer"] == "reproduced"
    assert v["At a fixed parameter count SNNs do better with fewer layers"] == "reproduced"
    assert v["Table 3: best SNN median 489.22 (1 layer)"] == "not reproduced (ours higher)"  # ours ~497, tight


def test_claims_that_fail_by_construction_are_not_reproduced(tmp_path):
    def score(net, layers, width, rng):  # everything the other way round
        if net == "ann":
            return (480 if layers == 1 else 300) + (150 if width > 128 else 0) + rng.uniform(-2, 2)
        return (495 if layers == 4 else 300) + rng.uniform(-100, 100)

    v = _verdicts(claims.claims_table(_runs(tmp_path, score), reps=300))
    assert v["ANNs spread more than SNNs for [64]*1 and above"] == "not reproduced"
    assert v["Best ANN has 2 or 4 layers"] == "not reproduced"
    assert v["Best SNN has 1 layer"] == "not reproduced"
    assert v["ANN performance drops past 128 neurons per layer"] == "not reproduced"
    assert v["At a fixed parameter count ANNs do better with more layers"] == "not reproduced"
