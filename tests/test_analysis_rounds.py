"""Seed rounds and the two evaluations in the report: an unfinished grid is
reported over its complete seed rounds, and runs are judged by their final
policy and, in a section of its own, by their best checkpoint."""
from __future__ import annotations

import pytest

from analysis import load as ld
from analysis import report

try:
    from .test_analysis_ledger import synthetic_grid, write_ledger
except ImportError:
    from test_analysis_ledger import synthetic_grid, write_ledger


@pytest.fixture(autouse=True)
def fewer_resamples(monkeypatch):
    monkeypatch.setattr(report, "BOOTSTRAP_REPS", 100)
    monkeypatch.setattr(report, "DEPTH_RESAMPLES", 100)


def _grid_with_pending(pending: dict[int, int]):
    """The synthetic 5-seed grid with seeds >= pending[i] of cell i pending."""
    rows = synthetic_grid("cartpole", topologies=([8], [8, 8]), updates=2)
    cells = {}
    for r in rows:
        cell = cells.setdefault((r["net"], tuple(r["topology"])), len(cells))
        if r["seed"] >= pending.get(cell, 5):
            r.update(status="pending", score=None, curve=None)
    return rows


def test_complete_seed_rounds_counts_the_rounds_every_cell_finished(tmp_path):
    rows = _grid_with_pending({0: 3, 1: 4, 2: 4})
    rows[0].update(status="failed", score=None)  # a failed run ends its round too
    runs = ld.load(write_ledger(tmp_path / "a", rows)).runs
    assert ld.complete_seed_rounds(runs) == 3
    assert set(ld.first_rounds(runs, 3)["seed"]) == {0, 1, 2}
    assert ld.complete_seed_rounds(ld.load(write_ledger(tmp_path / "b", _grid_with_pending({}))).runs) == 5
    assert ld.complete_seed_rounds(ld.load(write_ledger(tmp_path / "c", _grid_with_pending({2: 0}))).runs) == 0


def test_unfinished_report_covers_complete_rounds_only(tmp_path):
    d = tmp_path / "s"
    write_ledger(d, _grid_with_pending({0: 3, 1: 4, 2: 4}))
    report.write_report(d)
    md = (d / "report.md").read_text()
    assert "**3 complete seed rounds** of 5" in md and "seeds 0..2" in md
    best = (d / "tables" / "cartpole_best.tex").read_text()
    # Every cell's best row rests on 3 seeds, not on the 4-5 some cells have.
    summary = (d / "tables" / "cartpole_summary.tex").read_text()
    assert " & 3 & " in summary and " & 4 & " not in summary and " & 5 & " not in summary, summary
    assert best
    report.write_report(d, all_runs=True)
    assert "**3 complete seed rounds** of 5 (an unfinished sweep; every finished run is used)" \
        in (d / "report.md").read_text()


def test_best_checkpoint_section_judges_runs_by_their_best_evaluation(tmp_path):
    rows = synthetic_grid("cartpole", topologies=([8], [8, 8]), updates=2)
    for r in rows:
        r["score_best"] = 1000.0 + r["seed"] if r["net"] == "ann" else r["score"]
    d = tmp_path / "s"
    write_ledger(d, rows)
    report.write_report(d)
    md = (d / "report.md").read_text()
    assert "## Cartpole (best checkpoint)" in md
    final = (d / "tables" / "cartpole_best.tex").read_text()
    best = (d / "tables" / "cartpole_bestckpt_best.tex").read_text()
    assert "1,002" in best and "1,002" not in final  # ANN median over seeds 0-4 of 1000 + seed
    assert (d / "figures" / "cartpole_bestckpt_score_vs_architecture.png").stat().st_size > 1000
    # The same ledger gives the same report.
    first = (d / "report.md").read_bytes()
    report.write_report(d)
    assert (d / "report.md").read_bytes() == first


def test_combining_sweeps_pools_only_like_runs_and_counts_a_run_once(tmp_path):
    rows = synthetic_grid("cartpole", topologies=([8],), updates=2)
    same = {"settings": {"ppo": {"updates": 3}}}
    write_ledger(tmp_path / "a", rows, meta={"name": "a", **same})
    write_ledger(tmp_path / "b", rows[:3], meta={"name": "b", **same})          # 3 runs also in a
    write_ledger(tmp_path / "c", rows, meta={"name": "c", "settings": {"ppo": {"updates": 6}}})
    pooled = ld.load([tmp_path / "a", tmp_path / "b"])
    assert len(pooled.runs) == len(rows) and set(pooled.runs["series"]) == {"a + b"}
    assert "pooled" in pooled.combination and "3 run(s)" in pooled.combination
    apart = ld.load([tmp_path / "a", tmp_path / "c"])
    assert set(apart.runs["series"]) == {"a", "c"} and "separate series" in apart.combination
    report.write_report([tmp_path / "a", tmp_path / "c"], tmp_path / "out")
    md = (tmp_path / "out" / "report.md").read_text()
    assert "## Cartpole [a]" in md and "## Cartpole [c]" in md and "kept as separate series" in md
    (summary,) = [p.read_text() for p in (tmp_path / "out" / "tables").glob("cartpole_a_*_summary.tex")]
    assert " & 5 & " in summary  # 5 seeds per cell, not 10
