"""Tables: values on a synthetic ledger, the paper's columns, and rendering."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from analysis import tables
from analysis.load import load

try:
    from .test_analysis_ledger import OFFSETS, base_score, synthetic_grid, write_ledger
except ImportError:
    from test_analysis_ledger import OFFSETS, base_score, synthetic_grid, write_ledger


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    rows = synthetic_grid("cartpole") + synthetic_grid(
        "ant_v4", nets=("snn", "popsan"), topologies=([256], [512], [512, 512]))
    for r in rows:
        if r["task"] == "cartpole" and r["topology"] == [8]:
            r["train_seconds"] = 10.0 + r["seed"]  # 10..14
    return load(write_ledger(tmp_path_factory.mktemp("t"), rows)).runs


def test_paper_values_cite_tables():
    pv = tables.paper_values()
    assert pv["best"]["cartpole"] == {"ann": {"layers": 4, "score": 495.19},
                                      "snn": {"layers": 1, "score": 489.22}}
    assert pv["best"]["ant"]["ann"]["score"] == 6371.29 and pv["best"]["ant"]["snn"]["score"] == 5405.94
    assert pv["popsan_ratio"]["ant_v4"] == {"2 layers": 1.8, "cross-depth: 1 vs 2 layers": 4.4}
    assert set(pv["popsan_ratio"]["ant_v4"]) <= {label for label, _, _ in tables.FIG8_PANELS}
    assert len(pv["runtime"]["cartpole"]) == len(pv["runtime"]["ant"]) == 31  # 30 + Total
    assert pv["runtime"]["ant"]["Total"] == [459.96, 238.18, 313.56, 135.10]
    text = tables.PAPER_VALUES.read_text()
    assert "Table 2" in text and "Tables 3" in text and "Fig. 8" in text


def test_runtime_table(runs):
    rt = tables.runtime_table(runs)
    assert list(rt.columns.get_level_values("task").unique()) == ["cartpole", "ant_v4"]
    cp = rt["cartpole"].dropna(how="all")
    assert cp.loc["[8] * 1", ("train", "mean")] == 12.0
    # ANN and SNN pooled: 10..14 twice
    assert cp.loc["[8] * 1", ("train", "std")] == pytest.approx(np.std([10, 11, 12, 13, 14] * 2, ddof=1))
    assert cp.loc["[8] * 2", ("train", "mean")] == 12.0 and cp.loc["[8] * 2", ("train", "std")] == 0
    assert cp.loc["[8] * 1", ("train", "paper mean")] == 40.85
    assert cp.loc["[8] * 1", ("eval", "paper std")] == 3.30
    assert cp.loc["Total", ("eval", "mean")] == 2.0 and cp.loc["Total", ("train", "paper mean")] == 47.84
    assert list(cp.index) == ["[8] * 1", "[8] * 2", "[8] * 4", "[64] * 1", "[64] * 2",
                              "[64] * 4", "Total"]
    v4 = rt["ant_v4"].dropna(how="all")
    assert list(v4.index) == ["[256] * 1", "[512] * 1", "[512] * 2", "Total"]
    assert v4.loc["[512] * 1", ("train", "paper mean")] == 12104.90
    assert np.isnan(v4.loc["[256] * 1", ("train", "paper mean")])


def test_best_table(runs):
    best = tables.best_table(runs).set_index(["task", "net"])
    ann = best.loc[("cartpole", "ann")]
    assert ann["arch"] == "[64] * 4" and ann["layers"] == 4
    assert ann["median"] == base_score("ann", [64] * 4) + 2 and ann["q1"] == ann["median"] - 1
    assert (ann["paper layers"], ann["paper score"]) == (4, 495.19)
    snn = best.loc[("cartpole", "snn")]
    assert snn["arch"] == "[64] * 1" and (snn["paper layers"], snn["paper score"]) == (1, 489.22)
    assert np.isnan(best.loc[("ant_v4", "snn"), "paper score"])


def test_popsan_table(runs):
    t = tables.popsan_table(runs, reps=0)
    best = t[t["comparison"] != "same topology"].set_index("comparison")
    # the paper's order: 2 layers (left), 1 layer (right), then the cross-depth reading of 4.4x
    assert list(best.index) == ["2 layers", "1 layer", "cross-depth: 1 vs 2 layers"]
    assert best.loc["2 layers", "ours_arch"] == "[512] * 2" and best.loc["1 layer", "ours_arch"] == "[512] * 1"
    cross = best.loc["cross-depth: 1 vs 2 layers"]
    assert (cross["ours_arch"], cross["baseline_arch"]) == ("[512] * 1", "[512] * 2")
    ours, theirs = np.median(base_score("snn", [512]) + OFFSETS), np.median(base_score("popsan", [512] * 2) + OFFSETS)
    assert cross["ratio"] == ours / theirs and cross["difference"] == ours - theirs == 654 - 619
    assert list(best["paper ratio"].fillna(0)) == [1.8, 0, 4.4]
    same = t[t["comparison"] == "same topology"]
    assert list(same["ours_arch"]) == ["[256] * 1", "[512] * 1", "[512] * 2"]
    assert same["paper ratio"].isna().all() and (same["baseline"] == "popsan").all()


def _with_second_arm(runs, shift=0.0, negative=False):
    """A second PopSAN arm (e.g. its authors' PPO recipe) as net popsan_own, its
    returns the first arm's shifted (or negated)."""
    arm = runs[(runs["task"] == "ant_v4") & (runs["net"] == "popsan")].copy()
    arm["net"] = "popsan_own"
    arm["score"] = -arm["score"] if negative else arm["score"] + shift
    arm["run_id"] = arm["run_id"] + "/own"
    return pd.concat([runs, arm], ignore_index=True)


def test_a_second_popsan_arm_gets_its_own_rows_and_ratios(runs):
    both = _with_second_arm(runs, shift=100.0)
    comp = tables.popsan_comparison(both, reps=200)
    assert list(comp["baseline"]) == ["popsan"] * 3 + ["popsan_own"] * 3
    own = comp[comp["baseline"] == "popsan_own"].set_index("comparison")
    first = comp[comp["baseline"] == "popsan"].set_index("comparison")
    np.testing.assert_allclose(own["difference"], first["difference"] - 100.0)
    np.testing.assert_allclose(own["ratio"], first["ours_median"] / (first["baseline_median"] + 100.0))
    # each row's resampling stream comes from its key: the popsan rows do not move when an arm is added
    alone = tables.popsan_comparison(runs, reps=200).set_index("comparison")
    pd.testing.assert_frame_equal(alone, first)
    assert (own["ratio_low"] <= own["ratio"]).all() and (own["ratio"] <= own["ratio_high"]).all()
    same = tables.popsan_table(both, reps=0)
    assert (same["comparison"] == "same topology").sum() == 6


def test_no_ratio_where_a_median_is_not_positive(runs):
    comp = tables.popsan_comparison(_with_second_arm(runs, negative=True), reps=100)
    own = comp[comp["baseline"] == "popsan_own"]
    assert own[["ratio", "ratio_low", "ratio_high"]].isna().all().all()
    assert (own["difference"] > 0).all() and own["diff_low"].notna().all()  # the difference still shows


def test_status_and_problems(tmp_path):
    rows = synthetic_grid(topologies=([8],))
    rows[0].update(status="diverged", score=None, reason="non-finite loss")
    rows[1].update(status="failed", score=None, reason="2 attempts failed")
    rows[2].update(status="pending", score=None)
    runs = load(write_ledger(tmp_path, rows, job_errors={
        "cartpole/ann/[8]": "Traceback\n  ...\nValueError: bad"})).runs
    st = tables.status_table(runs).set_index("net")
    assert st.loc["ann", ["ok", "diverged", "failed", "pending", "total"]].tolist() == [2, 1, 1, 1, 5]
    prob = tables.problems_table(runs)
    assert prob[["status", "reason"]].values.tolist() == [["diverged", "non-finite loss"],
                                                           ["failed", "2 attempts failed"]]
    assert set(prob["job_error"]) == {"ValueError: bad"}


def test_markdown_exact():
    df = pd.DataFrame({"net": ["ann", "a|b"], "n": [20, 3], "median": [495.194, np.nan],
                       "p": [0.00012345, 0.5]})
    assert tables.to_markdown(df, {"p": 4}) == (
        "| net | n | median | p |\n"
        "|---|---:|---:|---:|\n"
        "| ann | 20 | 495.19 | 0.000123 |\n"
        "| a\\|b | 3 | - | 0.5000 |\n")
    assert tables.to_markdown(df.iloc[:0]) == "_(none)_\n"


def test_latex_escapes_and_groups():
    df = pd.DataFrame({"net_type": ["snn"], "score": [6371.29]})
    tex = tables.to_latex(df, caption="Best 50% & more", label="tab:x")
    assert r"net\_type & score \\" in tex and r"snn & 6,371.29 \\" in tex
    assert r"\caption{Best 50\% \& more}" in tex and r"\label{tab:x}" in tex
    cols = pd.MultiIndex.from_tuples([("cartpole", "train", "mean"), ("cartpole", "train", "std"),
                                      ("cartpole", "eval", "mean"), ("ant", "train", "mean")])
    grouped = pd.DataFrame([[1.0, 2.0, 3.0, 4.0]], columns=cols,
                           index=pd.Index(["[2] * 1"], name="architecture"))
    tex = tables.to_latex(grouped)
    assert r" & \multicolumn{3}{c}{cartpole} & \multicolumn{1}{c}{ant} \\ " \
           r"\cmidrule(lr){2-4} \cmidrule(lr){5-5}" in tex
    assert r"\multicolumn{2}{c}{train} & \multicolumn{1}{c}{eval} & \multicolumn{1}{c}{train}" in tex
    assert r"architecture & mean & std & mean & mean \\" in tex
    assert r"[2] * 1 & 1.00 & 2.00 & 3.00 & 4.00 \\" in tex


def test_learned_surrogate_table_medians_per_layer():
    """Hand-computed medians of each layer's decay and width; SG rows (no learned values) are left out."""
    runs = pd.DataFrame({
        "task": "tracking", "status": "ok", "net": ["lsg"] * 3 + ["sg"], "arch": "[8] * 2",
        "topology": [[8, 8]] * 4, "layers": 2, "width": 8, "n_params": 100,
        "score": [-1.0, -2.0, -3.0, -1.5],
        "metrics": [{"decay_0": 0.1, "decay_1": 0.3, "decay_2": 0.2, "width_0": 1.0, "width_1": 1.2},
                    {"decay_0": 0.2, "decay_1": 0.1, "decay_2": 0.2, "width_0": 1.1, "width_1": 1.0},
                    {"decay_0": 0.4, "decay_1": 0.2, "decay_2": 0.2, "width_0": 1.3, "width_1": 1.1},
                    {"members": 1}]})
    t = tables.learned_surrogate_table(runs)
    assert list(t.columns) == ["net", "arch", "n", "decay_0", "decay_1", "decay_2", "width_0", "width_1"]
    assert t["net"].tolist() == ["lsg"]
    row = t.iloc[0]
    assert (row["n"], row["decay_0"], row["decay_1"], row["width_0"], row["width_1"]) == (3, 0.2, 0.2, 1.1, 1.1)


def test_fig8_baselines_are_the_arms_that_train_popsan_whatever_their_names():
    """An arm is a Fig. 8 baseline because it trains PopSAN (base_net, from the sweep's stored
    settings), not because of its name: 'authors' training popsan is one, 'popsan_lr' training
    our SNN is not."""
    runs = pd.DataFrame({"task": "ant_v4", "status": "ok", "score": 1.0,
                         "net": ["snn", "popsan", "authors", "popsan_lr"],
                         "base_net": ["snn", "popsan", "popsan", "snn"]})
    assert tables.baseline_arms(runs) == ["popsan", "authors"]
    assert tables.baseline_arms(runs.drop(columns=["base_net"])) == ["popsan"]  # a table without arms


def test_arm_nets_read_from_the_stored_settings():
    from analysis.load import arm_nets
    meta = {"settings": {"arms": {"popsan_authors": {"net": "popsan", "ppo": {}}}}}
    assert arm_nets(meta) == {"popsan_authors": "popsan"} and arm_nets({}) == {} and arm_nets({"settings": {}}) == {}
