"""The paper's tables as DataFrames, and their Markdown and LaTeX renderings.

Each table function takes the tidy run table of :mod:`analysis.load` and
returns a DataFrame with a ``paper`` column (or columns) wherever the paper
gives a number; the paper's numbers come from ``paper_values.yaml`` beside
this file, which cites the table each one is from. :func:`to_markdown` and
:func:`to_latex` render any of them (no tabulate or Jinja2 needed).
"""
from __future__ import annotations

import functools
import html
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from analysis.load import arch_order, nets_in, scored, tasks_in
from analysis.stats import best_topology, group_seed, median_gap, summary

PAPER_VALUES = Path(__file__).with_name("paper_values.yaml")


@functools.cache
def paper_values() -> dict:
    """The paper's numbers (``paper_values.yaml``): keys ``runtime``, ``best``,
    ``popsan_ratio``."""
    with open(PAPER_VALUES) as f:
        return yaml.safe_load(f)


def runtime_table(runs: pd.DataFrame) -> pd.DataFrame:
    """Paper Table 2: per architecture (rows, Table 2's order, then ``Total``)
    and task, the mean and std over runs of the training and evaluation
    seconds, all nets of a task pooled, beside the paper's.

    Columns: a MultiIndex ``(task, phase, stat)`` with phase ``train`` /
    ``eval`` and stat ``mean, std, paper mean, paper std``. Runs without a
    timing (pending, failed) are left out. NaN where there is nothing; the
    paper's number appears only beside an architecture of ours, so
    ``table[task].dropna(how="all")`` is that task's own table.
    """
    timed = runs[np.isfinite(runs["train_seconds"].astype(float))
                 | np.isfinite(runs["eval_seconds"].astype(float))]
    tasks = tasks_in(timed)
    archs = arch_order(timed) if not timed.empty else []
    rows = archs + ["Total"]
    cols = pd.MultiIndex.from_tuples(
        [(t, ph, st) for t in tasks for ph in ("train", "eval")
         for st in ("mean", "std", "paper mean", "paper std")], names=["task", "phase", "stat"])
    out = pd.DataFrame(np.nan, index=pd.Index(rows, name="architecture"), columns=cols)
    paper = paper_values()["runtime"]
    for task in tasks:
        t = timed[timed["task"] == task]
        for row in rows:
            sel = t if row == "Total" else t[t["arch"] == row]
            for i, (ph, col) in enumerate((("train", "train_seconds"), ("eval", "eval_seconds"))):
                v = sel[col].to_numpy(float)
                v = v[np.isfinite(v)]
                if not v.size:
                    continue  # as Table 2's "-": no paper number beside an arch we did not run
                out.loc[row, (task, ph, "mean")] = v.mean()
                out.loc[row, (task, ph, "std")] = v.std(ddof=1) if v.size > 1 else np.nan
                p = paper.get(task, {}).get(row)
                if p is not None:
                    out.loc[row, (task, ph, "paper mean")] = p[2 * i]
                    out.loc[row, (task, ph, "paper std")] = p[2 * i + 1]
    out = out.dropna(how="all")
    return out


def best_table(runs: pd.DataFrame) -> pd.DataFrame:
    """Paper Tables 3 and 4: per task and net, the topology with the best median
    score (highest return, lowest loss) over its seeds, its layers, quartiles
    and IQM, beside the paper's best layers and score.

    Columns: ``task, net, arch, layers, n, median, q1, q3, iqm, paper layers,
    paper score``.
    """
    cols = ["task", "net", "arch", "layers", "n", "median", "q1", "q3", "iqm",
            "paper layers", "paper score"]
    summ = summary(runs, reps=0) if not scored(runs).empty else pd.DataFrame()
    paper = paper_values()["best"]
    rows = []
    for task in tasks_in(scored(runs)):
        for net in nets_in(scored(runs[runs["task"] == task])):
            s = summ[(summ["task"] == task) & (summ["net"] == net)]
            best = s[s["arch"] == best_topology(runs, task, net)].iloc[0]
            p = paper.get(task, {}).get(net, {})
            rows.append({"task": task, "net": net, "arch": best["arch"], "layers": best["layers"],
                         "n": best["n"], "median": best["median"], "q1": best["q1"],
                         "q3": best["q3"], "iqm": best["iqm"],
                         "paper layers": p.get("layers", np.nan),
                         "paper score": p.get("score", np.nan)})
    return pd.DataFrame(rows, columns=cols)


FIG8_PANELS = (("2 layers", 2, 2), ("1 layer", 1, 1), ("cross-depth: 1 vs 2 layers", 1, 2))
"""Paper Fig. 8's comparisons, in the paper's order (2 layers left, 1 layer
right), then the cross-depth one that its 4.4x reads as ("the best SpikeGym
network, which has 1 layer", against PopSAN at 2 layers): ``(label, our
layers, the baseline's layers)``."""

BASELINE_NET = "popsan"


def baseline_arms(runs: pd.DataFrame) -> list[str]:
    """The PopSAN arms among the nets of ``runs`` (in net order): ``popsan``
    and every arm that trains it (``base_net`` of analysis.load, from the
    sweep's settings; e.g. PopSAN under its authors' PPO), each its own series
    of Fig. 8 with its own ratios."""
    base = runs["base_net"] if "base_net" in runs else runs["net"]
    return [n for n in nets_in(runs) if (base[runs["net"] == n] == BASELINE_NET).any()]


GAP_COLUMNS = ["difference", "diff_low", "diff_high", "ratio", "ratio_low", "ratio_high"]


def popsan_comparison(runs: pd.DataFrame, task: str = "ant_v4", ours: str = "snn",
                      arms: Sequence[str] | None = None, reps: int = 2000,
                      seed: int = 0) -> pd.DataFrame:
    """Paper Fig. 8's numbers: per comparison of :data:`FIG8_PANELS` and per
    PopSAN arm (``arms``, default :func:`baseline_arms` of the task's nets),
    the best-median topology of ``ours`` and of the arm at the panel's depths
    (:func:`analysis.stats.best_topology`), their medians and seed counts, and
    :func:`analysis.stats.median_gap` of ours over the arm: the difference of
    medians and the ratio (only where both medians are positive), each with
    its 95% bootstrap interval (``reps`` resamples, a stream derived from the
    row's key, :func:`analysis.stats.group_seed`).

    Columns: ``comparison, ours_layers, baseline, baseline_layers, ours_arch,
    ours_n, ours_median, baseline_arch, baseline_n, baseline_median`` and
    :data:`GAP_COLUMNS`; rows only where both sides have a scored run.
    """
    ok = scored(runs[runs["task"] == task])
    arms = baseline_arms(ok) if arms is None else list(arms)
    rows = []
    for arm in arms:
        for label, our_layers, their_layers in FIG8_PANELS:
            mine = best_topology(ok, task, ours, our_layers)
            theirs = best_topology(ok, task, arm, their_layers)
            if mine is None or theirs is None:
                continue
            x = ok[(ok["net"] == ours) & (ok["arch"] == mine)]["score"].to_numpy(float)
            y = ok[(ok["net"] == arm) & (ok["arch"] == theirs)]["score"].to_numpy(float)
            gap = median_gap(x, y, reps=reps, seed=group_seed(seed, task, ours, mine, arm, theirs))
            rows.append(dict(comparison=label, ours_layers=our_layers, baseline=arm,
                             baseline_layers=their_layers, ours_arch=mine, ours_n=len(x),
                             ours_median=float(np.median(x)), baseline_arch=theirs, baseline_n=len(y),
                             baseline_median=float(np.median(y)), **gap))
    return pd.DataFrame(rows, columns=["comparison", "ours_layers", "baseline", "baseline_layers",
                                       "ours_arch", "ours_n", "ours_median", "baseline_arch",
                                       "baseline_n", "baseline_median", *GAP_COLUMNS])


def popsan_table(runs: pd.DataFrame, task: str = "ant_v4", ours: str = "snn", reps: int = 2000,
                 seed: int = 0) -> pd.DataFrame:
    """Paper Fig. 8's gaps as a table: the rows of :func:`popsan_comparison`
    beside the paper's ratio (``paper_values.yaml``: 1.8x at 2 layers, 4.4x
    for its 1-layer SNN, read as the cross-depth row), then, per PopSAN arm,
    the same gap for every topology both nets ran (``comparison = "same
    topology"``), since the paper does not say which widths it paired.
    Columns: ``comparison, baseline, ours_arch, ours_median, baseline_arch,
    baseline_median`` and :data:`GAP_COLUMNS`, ``paper ratio``."""
    best = popsan_comparison(runs, task, ours, reps=reps, seed=seed)
    paper = paper_values()["popsan_ratio"].get(task, {})
    best["paper ratio"] = best["comparison"].map(lambda c: paper.get(c, np.nan))
    ok = scored(runs[runs["task"] == task])
    rows = []
    for arm in baseline_arms(ok):
        for arch in arch_order(ok):
            x = ok[(ok["net"] == ours) & (ok["arch"] == arch)]["score"].to_numpy(float)
            y = ok[(ok["net"] == arm) & (ok["arch"] == arch)]["score"].to_numpy(float)
            if not (x.size and y.size):
                continue
            gap = median_gap(x, y, reps=reps, seed=group_seed(seed, task, ours, arch, arm, arch))
            rows.append(dict(comparison="same topology", baseline=arm, ours_arch=arch,
                             ours_median=float(np.median(x)), baseline_arch=arch,
                             baseline_median=float(np.median(y)), **gap))
    cols = ["comparison", "baseline", "ours_arch", "ours_median", "baseline_arch",
            "baseline_median", *GAP_COLUMNS, "paper ratio"]
    return pd.concat([best, pd.DataFrame(rows, columns=cols[:-1])], ignore_index=True).reindex(columns=cols)


def learned_surrogate_table(runs: pd.DataFrame, task: str = "tracking") -> pd.DataFrame:
    """What the learned-decay arms (LSG, LSG with a fixed width) learned: per
    (net, topology) the median over seeds of each layer's final decay beta and
    surrogate width (metrics ``decay_i``, ``width_i`` of runners/tracking.py;
    the last decay is the readout's). Columns: ``net, arch, n, decay_0...,
    width_0...``; empty when no run recorded them."""
    ok = scored(runs[runs["task"] == task])
    rows = []
    for (net, arch), g in ok.groupby(["net", "arch"], sort=False):
        metrics = pd.DataFrame([m if isinstance(m, dict) else {} for m in g["metrics"]])
        learned = sorted((c for c in metrics if c.startswith(("decay_", "width_"))),
                         key=lambda c: (c.split("_")[0], int(c.split("_")[1])))
        if learned:
            rows.append({"net": net, "arch": arch, "n": len(g), **metrics[learned].median().to_dict()})
    table = pd.DataFrame(rows)
    if table.empty:
        return table
    keyed = [c for c in table if c not in ("net", "arch", "n")]
    return table[["net", "arch", "n", *sorted(keyed, key=lambda c: (c.split("_")[0], int(c.split("_")[1])))]]


def status_table(runs: pd.DataFrame) -> pd.DataFrame:
    """Runs per task and net by status (``ok, diverged, failed, pending`` and any
    other), with a total column."""
    if runs.empty:
        return pd.DataFrame(columns=["task", "net", "total"])
    t = pd.crosstab([runs["task"], runs["net"]], runs["status"])
    order = [s for s in ("ok", "diverged", "failed", "pending") if s in t] + \
        sorted(set(t.columns) - {"ok", "diverged", "failed", "pending"})
    t = t[order]
    t["total"] = t.sum(axis=1)
    return t.reset_index()


def problems_table(runs: pd.DataFrame) -> pd.DataFrame:
    """The diverged and failed runs with their reasons: ``task, net, arch, seed,
    status, reason, job_error`` (last line of the job's traceback)."""
    bad = runs[runs["status"].isin(["diverged", "failed"])]

    def last_line(text):
        if not isinstance(text, str) or not text.strip():
            return ""
        return text.strip().splitlines()[-1]

    out = bad.assign(job_error=bad["job_error"].map(last_line))
    return out[["task", "net", "arch", "seed", "status", "reason", "job_error"]] \
        .sort_values(["task", "net", "arch", "seed"]).reset_index(drop=True)


# ---------------------------------------------------------------------------
# Rendering


def _cell(v, digits: int) -> str:
    if v is None:
        return ""
    if isinstance(v, (float, np.floating)):
        if math.isnan(v):
            return "-"
        if digits == 0 or (float(v).is_integer() and abs(v) >= 1e3):
            return f"{v:,.0f}"
        if v != 0 and abs(v) < 0.1:
            return f"{v:.3g}"  # small losses keep 3 significant digits
        return f"{v:,.{digits}f}"
    if isinstance(v, (int, np.integer)):
        return f"{v:,}" if abs(v) >= 10000 else str(v)
    if isinstance(v, (tuple, list)):
        return str(list(v))
    return str(v)


def _flat(df: pd.DataFrame) -> pd.DataFrame:
    """Index into columns, MultiIndex column names joined with spaces."""
    df = df.copy()
    if isinstance(df.columns, pd.MultiIndex):
        df.columns = [" ".join(str(c) for c in col if str(c)) for col in df.columns]
    if df.index.name is not None or isinstance(df.index, pd.MultiIndex):
        df = df.reset_index()
    return df


def _digits(col: str, digits: dict[str, int] | int) -> int:
    """Decimals of column ``col``: ``digits`` itself, or its entry for ``col``,
    or for a key ending in ``_`` that ``col`` starts with; default 2."""
    if isinstance(digits, int):
        return digits
    if col in digits:
        return digits[col]
    return next((d for key, d in digits.items() if key.endswith("_") and col.startswith(key)), 2)


def to_markdown(df: pd.DataFrame, digits: dict[str, int] | int = 2) -> str:
    """A GitHub-flavoured Markdown table of ``df`` (index kept if named).
    ``digits``: decimals for float columns, or a map from a substring of a
    column name to its decimals (default 2). NaN is written ``-``."""
    df = _flat(df)
    if df.empty:
        return "_(none)_\n"
    esc = lambda s: str(s).replace("|", "\\|").replace("\n", " ")  # noqa: E731
    head = "| " + " | ".join(esc(c) for c in df.columns) + " |"
    rule = "|" + "|".join("---:" if pd.api.types.is_numeric_dtype(df[c]) else "---"
                          for c in df.columns) + "|"
    body = ["| " + " | ".join(esc(_cell(v, _digits(str(c), digits))) for c, v in zip(df.columns, row))
            + " |" for row in df.itertuples(index=False)]
    return "\n".join([head, rule, *body]) + "\n"


_LATEX_SPECIAL = {"&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_", "{": r"\{",
                  "}": r"\}", "~": r"\textasciitilde{}", "^": r"\^{}", "\\": r"\textbackslash{}"}


def _tex(s: str) -> str:
    return "".join(_LATEX_SPECIAL.get(ch, ch) for ch in str(s))


def to_latex(df: pd.DataFrame, caption: str = "", label: str = "",
             digits: dict[str, int] | int = 2) -> str:
    """A ``table`` environment with a booktabs ``tabular`` of ``df`` (needs
    ``\\usepackage{booktabs}``). MultiIndex columns become grouped header
    rows (``\\multicolumn`` and ``\\cmidrule``), as the paper's Table 2. Same
    ``digits`` as :func:`to_markdown` (matched against the joined name)."""
    levels = df.columns.nlevels
    header_rows = []
    if levels > 1:
        n_index = df.index.nlevels if (df.index.name is not None
                                       or isinstance(df.index, pd.MultiIndex)) else 0
        tuples = list(df.columns)
        for lvl in range(levels - 1):
            cells, rules, start = [""] * n_index, [], n_index + 1
            i = 0
            while i < len(tuples):
                j = i
                while j < len(tuples) and tuples[j][:lvl + 1] == tuples[i][:lvl + 1]:
                    j += 1
                cells.append(rf"\multicolumn{{{j - i}}}{{c}}{{{_tex(tuples[i][lvl])}}}")
                rules.append(rf"\cmidrule(lr){{{start + i}-{start + j - 1}}}")
                i = j
            header_rows.append(" & ".join(cells) + r" \\ " + " ".join(rules))
    flat = _flat(df)
    names = list(flat.columns)
    if levels > 1:
        n_index = len(names) - len(df.columns)
        shown = names[:n_index] + [str(c[-1]) for c in df.columns]
    else:
        shown = names
    align = "".join("r" if pd.api.types.is_numeric_dtype(flat[c]) else "l" for c in names)
    lines = [r"\begin{table}[ht]", r"\centering"]
    if caption:
        lines.append(rf"\caption{{{_tex(caption)}}}")
    if label:
        lines.append(rf"\label{{{label}}}")
    lines += [rf"\begin{{tabular}}{{{align or 'l'}}}", r"\toprule", *header_rows,
              " & ".join(_tex(c) for c in shown) + r" \\", r"\midrule"]
    for row in flat.itertuples(index=False):
        lines.append(" & ".join(_tex(_cell(v, _digits(str(c), digits)))
                                for c, v in zip(names, row)) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
    return "\n".join(lines) + "\n"


def to_html(df: pd.DataFrame, digits: dict[str, int] | int = 2) -> str:
    """An HTML ``<table>`` of ``df``, cells formatted as in :func:`to_markdown`."""
    df = _flat(df)
    if df.empty:
        return "<p><em>(none)</em></p>"
    num = [pd.api.types.is_numeric_dtype(df[c]) for c in df.columns]
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in df.columns)
    body = "".join(
        "<tr>" + "".join(
            f'<td class="{"num" if n else "txt"}">{html.escape(_cell(v, _digits(str(c), digits)))}</td>'
            for c, v, n in zip(df.columns, row, num)) + "</tr>"
        for row in df.itertuples(index=False))
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


MACHINE_KEYS = ("cpu", "isa", "numerics", "threads", "torch", "cuda_device")
"""What tells two runs' machines apart, in the order the table shows them."""


def machines_table(runs: pd.DataFrame) -> pd.DataFrame:
    """Finished runs per machine (runs.machine): one row per distinct (CPU, ATen
    ISA, numerics, threads, torch, CUDA device), with its run count; runs from
    before the column was written count as "unrecorded"."""
    done = runs[runs["status"].isin(["ok", "diverged"])]
    if done.empty:
        return pd.DataFrame()
    keys = [tuple(str(m.get(k, "")) if isinstance(m, dict) and m else "unrecorded" if k == "cpu" else ""
                  for k in MACHINE_KEYS) for m in done["machine"]]
    counts = pd.Series(keys).value_counts()
    rows = [dict(zip(MACHINE_KEYS, key), runs=int(n)) for key, n in counts.items()]
    return pd.DataFrame(rows, columns=[*MACHINE_KEYS, "runs"])
