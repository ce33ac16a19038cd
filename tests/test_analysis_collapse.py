"""The collapse study's table: rates, Fisher and the paired McNemar test, on
two hand-made arms."""
from __future__ import annotations

from analysis import collapse
from analysis.load import load

try:
    from .test_analysis_ledger import synthetic_grid, write_ledger
except ImportError:
    from test_analysis_ledger import synthetic_grid, write_ledger


def test_collapse_table_counts_paired_seeds(tmp_path):
    arms = []
    for name, collapsed in (("a", {0, 1, 2}), ("b", {2})):
        rows = synthetic_grid("cartpole", nets=("ann",), topologies=([32],), updates=2)
        for r in rows:  # 5 seeds; the listed ones end below the threshold
            r["score"] = 20.0 if r["seed"] in collapsed else 499.0
            r["score_best"] = r["score"]
        arms.append(load(write_ledger(tmp_path / name, rows)).runs)
    table = collapse.collapse_table(*arms, names=("a", "b"))
    row = table.iloc[0]
    assert row["seeds"] == 5 and row["collapsed (a)"] == "3/5" and row["collapsed (b)"] == "1/5"
    assert row["only a / only b"] == "2 / 0"
    assert float(row["McNemar p"]) == 0.5   # two discordant pairs, both one way: 2 * 0.5^2
    assert table.iloc[-1]["cell"] == "all cells"
