"""The paper's Cartpole claims (Results section, Fig. 4/5 and Table 3), each
as a statistic of a sweep's runs with its uncertainty and a verdict.

Every statistic resamples seeds within each (net, topology) cell (the
stratified bootstrap of :mod:`analysis.stats`), so none assumes that two
groups spread alike; each claim's resampling stream is derived from the claim's
name, so a claim's interval does not depend on which other claims are computed.
Verdicts, per claim:

- *reproduced*: the interval (or test) supports the claim at 95%;
- *not reproduced*: the interval excludes the claim (the opposite holds at 95%),
  or the point estimate contradicts it and its support is below 5%;
- *inconclusive*: everything in between.

``claims_table(runs)`` returns one row per claim; the report prints it for a
Cartpole sweep and REPRODUCTION.md quotes it (``python -m analysis.claims``).
"""
from __future__ import annotations

import sys
import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats as sps

from analysis.load import load, scored, with_evaluation
from analysis.tables import paper_values

REPS = 2000
SEED = 0
LEVEL = 0.95

COLUMNS = ["claim", "paper", "statistic", "estimate", "interval", "seeds", "verdict", "shown in"]


def _cells(runs: pd.DataFrame, net: str) -> dict[str, dict]:
    """arch -> {layers, width, n_params, scores [n]} of one net's scored runs."""
    out = {}
    for arch, g in scored(runs[runs["net"] == net]).groupby("arch"):
        out[arch] = {"layers": int(g["layers"].iloc[0]), "width": int(g["width"].iloc[0]),
                     "n_params": float(g["n_params"].iloc[0]), "scores": g["score"].to_numpy(float)}
    return out


def _rng(name: str) -> np.random.Generator:
    return np.random.default_rng(SEED + zlib.crc32(name.encode()))


def _bootstrap(cells: dict[str, dict], stat: Callable[[dict[str, np.ndarray]], float], name: str,
               reps: int = REPS) -> tuple[float, float, float]:
    """(estimate, low, high) of ``stat({arch: scores})``, resampling seeds within every cell."""
    point = stat({a: c["scores"] for a, c in cells.items()})
    rng = _rng(name)
    draws = np.empty(reps)
    for i in range(reps):
        draws[i] = stat({a: c["scores"][rng.integers(0, len(c["scores"]), len(c["scores"]))]
                         for a, c in cells.items()})
    draws = draws[np.isfinite(draws)]
    if not len(draws):
        return point, np.nan, np.nan
    low, high = np.percentile(draws, [100 * (1 - LEVEL) / 2, 100 * (1 + LEVEL) / 2])
    return float(point), float(low), float(high)


def _verdict_interval(low: float, high: float, claimed_sign: int) -> str:
    """The claim is ``sign(statistic) == claimed_sign``."""
    if not np.isfinite(low):
        return "inconclusive"
    lo, hi = sorted((claimed_sign * low, claimed_sign * high))
    if lo > 0:
        return "reproduced"
    if hi < 0:
        return "not reproduced"
    return "inconclusive"


def _seeds(cells: dict[str, dict]) -> str:
    n = [len(c["scores"]) for c in cells.values()]
    return f"{min(n)}-{max(n)} per cell" if n and min(n) != max(n) else (f"{n[0]} per cell" if n else "-")


def _median_of(scores: dict[str, np.ndarray], archs: list[str]) -> float:
    parts = [scores[a] for a in archs if a in scores]
    return float(np.median(np.concatenate(parts))) if parts else np.nan


def _best(scores: dict[str, np.ndarray], cells: dict[str, dict]) -> str:
    """The best-median arch, ties as :func:`analysis.stats.best_topology` (fewer
    parameters, then fewer layers, then the smaller width)."""
    return min(scores, key=lambda a: (-np.median(scores[a]), cells[a]["n_params"], cells[a]["layers"],
                                      cells[a]["width"]))


def _iqr(x: np.ndarray) -> float:
    q1, q3 = np.percentile(x, [25, 75])
    return float(q3 - q1)


def claims_table(runs: pd.DataFrame, reps: int = REPS) -> pd.DataFrame:
    """One row per Cartpole claim (:data:`COLUMNS`) from the runs of one task."""
    runs = runs[runs["task"] == "cartpole"]
    ann, snn = _cells(runs, "ann"), _cells(runs, "snn")
    if not ann or not snn:
        return pd.DataFrame(columns=COLUMNS)
    rows = []
    wide = [a for a in ann if ann[a]["width"] >= 64 and a in snn]

    # Each claim needs its cells; a reduced grid gets the rows it can support.
    # 1. ANNs spread more than SNNs from [64]*1 on (Fig. 4).
    more = sum(_iqr(ann[a]["scores"]) > _iqr(snn[a]["scores"]) for a in wide)
    p = sps.binomtest(more, len(wide), 0.5, alternative="greater").pvalue if wide else np.nan
    rows.append(None if not wide else dict(claim="ANNs spread more than SNNs for [64]*1 and above",
                     paper="Fig. 4; Results: 'ANNs have a higher standard deviation'",
                     statistic="topologies (width >= 64) where IQR(ANN) > IQR(SNN); one-sided sign test",
                     estimate=f"{more} of {len(wide)}", interval=f"p = {p:.2g}",
                     seeds=_seeds(ann), shown_in="score_vs_architecture, summary table",
                     verdict="reproduced" if p < 1 - LEVEL else
                     ("not reproduced" if more < len(wide) / 2 and sps.binomtest(
                         more, len(wide), 0.5, alternative="less").pvalue < 1 - LEVEL else "inconclusive")))

    # 2. Best ANN at 2 or 4 layers, best SNN at 1 layer (Fig. 4, Table 3).
    for net, cells, claimed, text in (("ann", ann, {2, 4}, "Best ANN has 2 or 4 layers"),
                                      ("snn", snn, {1}, "Best SNN has 1 layer")):
        def best_depth(scores, cells=cells):
            return cells[_best(scores, cells)]["layers"]

        point = best_depth({a: c["scores"] for a, c in cells.items()})
        rng = _rng(f"best-depth/{net}")
        hits = np.mean([best_depth({a: c["scores"][rng.integers(0, len(c["scores"]), len(c["scores"]))]
                                    for a, c in cells.items()}) in claimed for _ in range(reps)])
        verdict = ("reproduced" if point in claimed and hits >= LEVEL else
                   "not reproduced" if point not in claimed and hits <= 1 - LEVEL else "inconclusive")
        rows.append(dict(claim=text, paper="Results; Table 3 (ANN 4 layers, SNN 1 layer)",
                         statistic="layers of the topology with the best median (ties: stats.best_topology); "
                                   "bootstrap share of resamples where it has the claimed depth",
                         estimate=f"{point} layer{'s' * (point != 1)}", interval=f"{hits:.0%} of resamples",
                         seeds=_seeds(cells), shown_in="best table (Table 3)", verdict=verdict))

    # 3. ANN performance drops past 128 neurons per layer (Fig. 4).
    mid = [a for a, c in ann.items() if 32 <= c["width"] <= 128]
    big = [a for a, c in ann.items() if c["width"] > 128]
    est, lo, hi = _bootstrap(ann, lambda s: _median_of(s, big) - _median_of(s, mid), "ann-drop", reps)
    rows.append(None if not (mid and big) else dict(claim="ANN performance drops past 128 neurons per layer",
                     paper="Results: 'drop in performance ... more than 128 neurons per layer'",
                     statistic="median(ANN, width > 128) - median(ANN, width 32-128), all depths pooled",
                     estimate=f"{est:.1f}", interval=f"[{lo:.1f}, {hi:.1f}]", seeds=_seeds(ann),
                     shown_in="score_vs_architecture", verdict=_verdict_interval(lo, hi, -1)))

    # 4. SNNs are more stable across architectures (width >= 64).
    def spread_across(scores_a, scores_s):
        return (_iqr(np.array([np.median(scores_s[a]) for a in wide]))
                - _iqr(np.array([np.median(scores_a[a]) for a in wide])))

    both = {f"a/{a}": ann[a] for a in wide} | {f"s/{a}": snn[a] for a in wide}
    est, lo, hi = _bootstrap(both, lambda s: spread_across({k[2:]: v for k, v in s.items() if k[0] == "a"},
                                                           {k[2:]: v for k, v in s.items() if k[0] == "s"}),
                             "snn-stable", reps) if len(wide) > 1 else (np.nan,) * 3
    rows.append(None if len(wide) < 2 else dict(claim="SNNs are more stable across architectures than ANNs",
                     paper="Results: 'SNNs tend to be more stable across architectures'",
                     statistic="IQR over topologies (width >= 64) of the cell medians: SNN - ANN",
                     estimate=f"{est:.1f}", interval=f"[{lo:.1f}, {hi:.1f}]", seeds=_seeds(snn),
                     shown_in="score_vs_architecture", verdict=_verdict_interval(lo, hi, -1)))

    # 5. Deeper SNNs degrade below 64 or above 512 neurons per layer.
    deep = {a: c for a, c in snn.items() if c["layers"] > 1}
    inside = [a for a, c in deep.items() if 64 <= c["width"] <= 512]
    for side, archs in (("below 64", [a for a, c in deep.items() if c["width"] < 64]),
                        ("above 512", [a for a, c in deep.items() if c["width"] > 512])):
        if not archs or not inside:
            continue
        est, lo, hi = _bootstrap(deep, lambda s, archs=archs: _median_of(s, archs) - _median_of(s, inside),
                                 f"snn-deep-{side}", reps)
        rows.append(dict(claim=f"2- and 4-layer SNNs degrade {side} neurons per layer",
                         paper="Results: 'unless the number of neurons per layer is too low (below 64) "
                               "or too high (more than 512)'",
                         statistic=f"median(SNN 2-4 layers, width {side}) - median(SNN 2-4 layers, width 64-512)",
                         estimate=f"{est:.1f}", interval=f"[{lo:.1f}, {hi:.1f}]", seeds=_seeds(deep),
                         shown_in="score_vs_architecture", verdict=_verdict_interval(lo, hi, -1)))

    # 6. At a fixed parameter count ANNs do better with more layers, SNNs with fewer (Fig. 5).
    for net, cells, sign, text in (("ann", ann, 1, "At a fixed parameter count ANNs do better with more layers"),
                                   ("snn", snn, -1, "At a fixed parameter count SNNs do better with fewer layers")):
        bins = {a: int(np.floor(2 * np.log10(c["n_params"]))) for a, c in cells.items() if c["n_params"] >= 100}
        strata = [b for b in sorted(set(bins.values()))
                  if {cells[a]["layers"] == 1 for a in bins if bins[a] == b} == {True, False}]

        def effect(scores, bins=bins, strata=strata, cells=cells):
            diffs = [_median_of(scores, [a for a in bins if bins[a] == b and cells[a]["layers"] > 1])
                     - _median_of(scores, [a for a in bins if bins[a] == b and cells[a]["layers"] == 1])
                     for b in strata]
            return float(np.mean(diffs)) if diffs else np.nan

        if not strata:
            continue
        est, lo, hi = _bootstrap({a: cells[a] for a in bins}, effect, f"params-depth/{net}", reps)
        rows.append(dict(claim=text, paper="Fig. 5 and its text (networks above ~100 parameters)",
                         statistic="mean over half-decade parameter bins holding both depths of "
                                   "median(2-4 layers) - median(1 layer)",
                         estimate=f"{est:.1f} ({len(strata)} bins)", interval=f"[{lo:.1f}, {hi:.1f}]",
                         seeds=_seeds(cells), shown_in="score_vs_params",
                         verdict=_verdict_interval(lo, hi, sign)))

    # 7. Table 3's two values.
    paper = paper_values()["best"]["cartpole"]
    for net, cells in (("ann", ann), ("snn", snn)):
        arch = _best({a: c["scores"] for a, c in cells.items()}, cells)
        value = paper[net]["score"]
        est, lo, hi = _bootstrap({arch: cells[arch]}, lambda s, arch=arch: float(np.median(s[arch])),
                                 f"table3/{net}", reps)
        inside = lo <= value <= hi
        side = "" if inside or not np.isfinite(lo) else (" (ours higher)" if lo > value else " (ours lower)")
        n_layers = paper[net]["layers"]
        rows.append(dict(claim=f"Table 3: best {net.upper()} median {value} ({n_layers} layer{'s' * (n_layers != 1)})",
                         paper="Table 3", statistic=f"median of our best {net.upper()} ({arch})",
                         estimate=f"{est:.2f}", interval=f"[{lo:.2f}, {hi:.2f}]", seeds=_seeds({arch: cells[arch]}),
                         shown_in="best table (Table 3)",
                         verdict="reproduced" if inside else f"not reproduced{side}"))
    # 8. Table 2's runtime, beside ours (their GPU, our CPU: a comparison of machines, not a claim).
    timed = scored(runs).dropna(subset=["train_seconds"])
    total = paper_values()["runtime"].get("cartpole", {}).get("Total")  # [train, std, eval, std]
    if not timed.empty and total:
        rows.append(dict(claim=f"Table 2: {total[0]} s training, {total[2]} s evaluation per run (mean)",
                         paper="Table 2, Total row (Isaac Gym on a GPU)",
                         statistic="our mean train_seconds / eval_seconds per run (torch Cartpole on one CPU "
                                   "thread, two runs side by side on 2 cores; wall time, so a loaded machine inflates it)",
                         estimate=f"{timed['train_seconds'].mean():.1f} s / {timed['eval_seconds'].mean():.1f} s",
                         interval="-", seeds=_seeds(ann), shown_in="runtime table (Table 2)",
                         verdict="not comparable (GPU vs CPU)"))
    out = pd.DataFrame([r for r in rows if r]).rename(columns={"shown_in": "shown in"})
    return out[COLUMNS]


def claims_both(runs: pd.DataFrame, reps: int = REPS) -> pd.DataFrame:
    """:func:`claims_table` judged by the final policy and by the best checkpoint, side by side."""
    final = claims_table(with_evaluation(runs, "final"), reps)
    best = claims_table(with_evaluation(runs, "best"), reps) if runs["score_best"].notna().any() else None
    if best is None or best.empty:
        return final
    # Matched by claim: a claim one evaluation's cells cannot support is missing from that side only.
    cols = ["estimate", "interval", "verdict"]
    out = pd.concat([final, best]).drop_duplicates("claim")[["claim", "paper", "statistic", "seeds", "shown in"]]
    for name, t in (("final", final), ("best", best)):
        out = out.merge(t[["claim", *cols]].rename(columns={c: f"{c} ({name})" for c in cols}),
                        on="claim", how="left")
    order = ["claim", "paper", "statistic", *[f"{c} ({n})" for n in ("final", "best") for c in cols],
             "seeds", "shown in"]
    return out[order].fillna("-")


def to_markdown(df: pd.DataFrame) -> str:
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for row in df.itertuples(index=False):
        lines.append("| " + " | ".join(str(v).replace("|", "/") for v in row) + " |")
    return "\n".join(lines) + "\n"


BEGIN, END = "<!-- claims:begin -->", "<!-- claims:end -->"


def main(argv: list[str]) -> int:
    """``python -m analysis.claims SWEEP [--all-runs] [--update FILE]``: print the
    claim table as markdown, or write it between FILE's claims markers."""
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: python -m analysis.claims SWEEP [--all-runs] [--update REPRODUCTION.md]", file=sys.stderr)
        return 2
    from analysis.load import complete_seed_rounds, first_rounds

    try:
        sweep = load(Path(argv[0]))
    except (FileNotFoundError, ValueError) as e:
        print(f"python -m analysis.claims: {e}", file=sys.stderr)
        return 2
    runs = sweep.runs
    n = complete_seed_rounds(runs)
    if "--all-runs" not in argv and n:
        runs = first_rounds(runs, n)
    commits = sorted({str((m or {}).get("git_commit") or "-")[:12] for m in sweep.meta.values()})
    table = claims_both(runs)
    tally = "; ".join(
        f"{name}: " + ", ".join(f"{(table[f'verdict ({name})'].str.startswith(v)).sum()} {v}"
                                for v in ("reproduced", "not reproduced", "inconclusive"))
        for name in ("final", "best") if f"verdict ({name})" in table)
    diverged = int((runs["status"] == "diverged").sum())
    block = (f"{BEGIN}\n_Written by `python -m analysis.claims {argv[0]} --update` from the ledger: "
             f"{n} complete seed rounds ({len(runs)} runs, {diverged} diverged), trained at commit "
             f"{', '.join(commits)}. Verdicts, {tally}._\n\n" + to_markdown(table) + END)
    if "--update" in argv:
        target = Path(argv[argv.index("--update") + 1])
        text = target.read_text()
        if BEGIN not in text or END not in text:
            print(f"{target}: no {BEGIN} ... {END} block", file=sys.stderr)
            return 2
        head, rest = text.split(BEGIN, 1)
        target.write_text(head + block + rest.split(END, 1)[1])
        print(f"{target}: claims block updated ({n} complete seed rounds)")
    else:
        print(block)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
