"""The collapse study: do Cartpole ANN runs collapse less when the value
scaler absorbs the returns only (``ppo.value_scaler_update=returns``)?

Two sweeps of ``+experiment=collapse_study``, one per rule, with the same
cells and seeds. A run *collapses* when its evaluation return ends below
:data:`THRESHOLD` (the criterion of the skrl comparison: a solved Cartpole
policy scores ~500). Per cell and pooled: the collapse rates, Fisher's exact
test of the two rates, and, because a seed gives both arms the same initial
network and environment states, McNemar's exact test on the seed pairs.

    python -m analysis.collapse results/collapse_study/values_and_returns results/collapse_study/returns [--out DIR]

writes ``collapse.md`` and ``figures/collapse.png`` into DIR (default: the
parent of the first sweep).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from scipy import stats as sps

from analysis.claims import to_markdown
from analysis.load import EVALUATIONS, arch_order, load

THRESHOLD = 450.0
NEVER_LEARNED = 300.0
"""A collapsed run whose training return never reached this in any update never
learned, rather than fell from a solved policy."""


def _arm(path: Path) -> tuple[str, pd.DataFrame, pd.Series]:
    sweep = load(Path(path))
    meta = next(iter(sweep.meta.values()), {}) or {}
    rule = (meta.get("settings") or {}).get("ppo", {}).get("value_scaler_update") or Path(path).name
    return rule, sweep.runs[sweep.runs["status"].isin(("ok", "diverged"))], _peaks(sweep.curves)


def _mcnemar(a: np.ndarray, b: np.ndarray) -> tuple[int, int, float]:
    """Seeds collapsed in a only, in b only, and the exact two-sided McNemar p."""
    only_a, only_b = int((a & ~b).sum()), int((~a & b).sum())
    n = only_a + only_b
    p = sps.binomtest(only_a, n, 0.5).pvalue if n else 1.0
    return only_a, only_b, float(p)


def _peaks(sweep_curves: pd.DataFrame) -> pd.Series:
    """Highest training return of each run over its updates, by run_id."""
    return sweep_curves.groupby("run_id")["episode_return"].max()


def collapse_table(base: pd.DataFrame, other: pd.DataFrame, names: tuple[str, str],
                   evaluation: str = "final", peaks: tuple[pd.Series, pd.Series] | None = None) -> pd.DataFrame:
    """Per cell and pooled: seeds, collapses per arm, Fisher and McNemar p-values.
    A run without a score (diverged, or no best checkpoint) counts as collapsed."""
    col = EVALUATIONS[evaluation]
    rows = []
    cells = [a for a in arch_order(base) if a in set(other["arch"])] + ["all"]
    for arch in cells:
        a = base if arch == "all" else base[base["arch"] == arch]
        b = other if arch == "all" else other[other["arch"] == arch]
        keys = ["arch", "seed"]
        both = a[keys + [col]].merge(b[keys + [col]], on=keys, suffixes=("_a", "_b"))
        ca = ~(both[f"{col}_a"].to_numpy(float) >= THRESHOLD)
        cb = ~(both[f"{col}_b"].to_numpy(float) >= THRESHOLD)
        n = len(both)
        fisher = sps.fisher_exact([[ca.sum(), n - ca.sum()], [cb.sum(), n - cb.sum()]])[1] if n else np.nan
        only_a, only_b, p_mc = _mcnemar(ca, cb)
        never = {}
        if peaks is not None:
            for side, runs_, collapsed, peak in (("a", a, ca, peaks[0]), ("b", b, cb, peaks[1])):
                ids = runs_.set_index(keys).loc[list(zip(both["arch"], both["seed"])), "run_id"].to_numpy()
                never[side] = int((collapsed & (peak.reindex(ids).to_numpy(float) < NEVER_LEARNED)).sum())
        rows.append({"cell": f"ANN {arch}" if arch != "all" else "all cells", "seeds": n,
                     f"collapsed ({names[0]})": f"{ca.sum()}/{n}", f"collapsed ({names[1]})": f"{cb.sum()}/{n}",
                     "Fisher p": f"{fisher:.3g}", f"only {names[0]} / only {names[1]}": f"{only_a} / {only_b}",
                     "McNemar p": f"{p_mc:.3g}",
                     f"median return ({names[0]})": f"{np.nanmedian(both[f'{col}_a']):.1f}" if n else "-",
                     f"median return ({names[1]})": f"{np.nanmedian(both[f'{col}_b']):.1f}" if n else "-",
                     **({f"collapsed, never learned ({names[0]} / {names[1]})": f"{never['a']} / {never['b']}"}
                        if never else {})})
    return pd.DataFrame(rows)


def collapse_figure(base: pd.DataFrame, other: pd.DataFrame, names: tuple[str, str]):
    """Final evaluation return of every seed, per cell and arm, with the threshold."""
    cells = [a for a in arch_order(base) if a in set(other["arch"])]
    fig = Figure(figsize=(7, 3.6), layout="constrained")
    ax = fig.subplots()
    colours = ("tab:grey", "tab:green")
    rng = np.random.default_rng(0)
    for i, arch in enumerate(cells):
        for j, (runs, name) in enumerate(((base, names[0]), (other, names[1]))):
            y = runs.loc[runs["arch"] == arch, "eval_return"].to_numpy(float)
            y = np.where(np.isfinite(y), y, np.nan)
            x = i + (j - 0.5) * 0.35 + rng.uniform(-0.07, 0.07, len(y))
            collapsed = int((~(y >= THRESHOLD)).sum())
            ax.scatter(x, y, s=14, color=colours[j], alpha=0.8,
                       label=f"{name}" if i == 0 else None)
            ax.text(i + (j - 0.5) * 0.35, -40, f"{collapsed}/{len(y)}", ha="center", fontsize=8, color=colours[j])
    ax.axhline(THRESHOLD, color="k", lw=0.8, ls="--")
    ax.set_xticks(range(len(cells)), [f"ANN {a}" for a in cells])
    ax.set_ylabel("final evaluation return")
    ax.set_ylim(-60, 520)
    ax.set_title(f"Cartpole collapses (below {THRESHOLD:.0f}; counts under each arm) by value-scaler rule",
                 fontsize=9)
    ax.legend(title="value scaler absorbs", fontsize=8, title_fontsize=8, loc="center right")
    return fig


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="python -m analysis.collapse", description=__doc__.splitlines()[0])
    ap.add_argument("base", type=Path)
    ap.add_argument("other", type=Path)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    try:
        (name_a, a, peak_a), (name_b, b, peak_b) = _arm(args.base), _arm(args.other)
    except (FileNotFoundError, ValueError) as e:
        print(f"python -m analysis.collapse: {e}", file=sys.stderr)
        return 2
    out = args.out or args.base.parent
    (out / "figures").mkdir(parents=True, exist_ok=True)
    fig = collapse_figure(a, b, (name_a, name_b))
    fig.savefig(out / "figures" / "collapse.png", dpi=120, metadata={"Software": None})
    text = [f"# Collapse study: value scaler rule `{name_a}` vs `{name_b}`", "",
            f"Generated by `python -m analysis.collapse {args.base} {args.other}`. A run collapses when "
            f"its evaluation return is below {THRESHOLD:.0f}; same seeds in both arms. \"Never learned\": "
            f"a collapsed run whose training return stayed below {NEVER_LEARNED:.0f} in every update.", ""]
    for evaluation in EVALUATIONS:
        text += [f"## {evaluation} policy", "",
                 to_markdown(collapse_table(a, b, (name_a, name_b), evaluation, (peak_a, peak_b)))]
    text += ["![collapses](figures/collapse.png)", ""]
    (out / "collapse.md").write_text("\n".join(text))
    print(out / "collapse.md")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
