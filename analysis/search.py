"""The report's section on an Optuna search (sweep/search.py): best trials,
Optuna's optimisation history, intermediate values, parameter importances and
parallel coordinates, drawn by ``optuna.visualization.matplotlib``.

Like the rest of ``analysis``, it reads only the ledger: the ``trials`` table
(one row per trial: state, value, params and distributions as JSON, the
intermediate training returns) and the ``search`` meta key. The plots need an
``optuna.Study``, so :func:`study_from_trials` rebuilds one in memory from
those rows; the journal the driver searched with is never opened, and a copy
of the ledger alone gives the same report. Optuna does not import torch.
"""
from __future__ import annotations

import json
import warnings

import numpy as np
import pandas as pd

from analysis.load import connect, ledger_path, table_names

BEST = 10
"""Rows of the best-trials table."""

LEGEND_MAX = 20
"""A plot with more legend entries (one per trial) drops its legend."""


def read_trials(sources) -> pd.DataFrame:
    """The ``trials`` tables of one or several ledgers, one row per trial:
    ``sweep, study, direction, number, job_id, state, value, params (dict),
    distributions (dict of JSON), intermediate (dict update -> value),
    user_attrs (dict), started_at, finished_at``. Empty if no ledger has one."""
    frames = []
    for source in sources:
        con = connect(ledger_path(source))
        try:
            if "trials" not in table_names(con):
                continue
            meta = dict(con.execute("SELECT key, value FROM meta").fetchall()) \
                if "meta" in table_names(con) else {}
            df = pd.read_sql_query("SELECT * FROM trials ORDER BY study, number", con)
        finally:
            con.close()
        search = json.loads(meta.get("search", "{}") or "{}")
        df["sweep"] = json.loads(meta["name"]) if "name" in meta else ledger_path(source).parent.name
        df["direction"] = search.get("direction", "maximize")
        for col in ("params", "distributions", "intermediate", "user_attrs"):
            df[col] = df[col].map(lambda t: json.loads(t) if isinstance(t, str) else {})
        frames.append(df)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def study_from_trials(trials: pd.DataFrame):
    """An in-memory ``optuna.Study`` holding the finished trials of one study
    (rows of :func:`read_trials` with one ``study``); the plots' input.
    Trials failed by an interrupted driver (rerun as new trials) are left out."""
    import optuna
    from optuna.distributions import json_to_distribution
    from optuna.trial import TrialState, create_trial

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    direction = trials["direction"].iloc[0] if len(trials) else "maximize"
    study = optuna.create_study(direction=direction,
                                study_name=str(trials["study"].iloc[0]) if len(trials) else None)
    for row in trials.itertuples(index=False):
        state = TrialState[row.state]
        if not state.is_finished() or row.user_attrs.get("interrupted"):
            continue
        value = None if row.value is None or not np.isfinite(row.value) else float(row.value)
        if state == TrialState.COMPLETE and value is None:
            continue
        study.add_trial(create_trial(
            state=state, value=value if state != TrialState.FAIL else None,
            params=row.params,
            distributions={k: json_to_distribution(d) for k, d in row.distributions.items()},
            intermediate_values={int(k): v for k, v in row.intermediate.items()},
            user_attrs=row.user_attrs))
    return study


def param_names(trials: pd.DataFrame) -> list[str]:
    """The search space's parameter names, as the ledger's trials store them:
    every name in some trial's ``params``, in the order the trials drew them
    (sweep.search.SPACE's order, which Optuna keeps). Read from the rows, not
    listed here: analysis never imports sweep, and a ledger of an older or
    newer space reports its own names.

        rows with params {"net", "layers"} then {"net", "layers", "decay"} -> ["net", "layers", "decay"]"""
    names: dict[str, None] = {}
    for params in trials["params"]:
        names.update(dict.fromkeys(params))
    return list(names)


def param_digits(trials: pd.DataFrame) -> dict[str, int]:
    """Decimals per numeric parameter, from the stored Optuna distributions:
    0 for an int range, 3 for a float range (categorical ones have none)."""
    kinds = {name: json.loads(d)["name"] if isinstance(d, str) else d.get("name")
             for dists in trials["distributions"] for name, d in dists.items()}
    return {name: {"IntDistribution": 0, "FloatDistribution": 3}[kind]
            for name, kind in kinds.items() if kind in ("IntDistribution", "FloatDistribution")}


def state_counts(trials: pd.DataFrame) -> dict[str, int]:
    """Trials per state, interrupted ones apart (``INTERRUPTED``)."""
    interrupted = trials["user_attrs"].map(lambda a: bool(a.get("interrupted")))
    counts = trials.loc[~interrupted, "state"].value_counts().to_dict()
    if interrupted.any():
        counts["INTERRUPTED"] = int(interrupted.sum())
    return {k: int(v) for k, v in sorted(counts.items())}


def best_trials(trials: pd.DataFrame, n: int = BEST) -> pd.DataFrame:
    """The n best complete trials: number, value and one column per parameter
    (NaN where it does not apply, e.g. decay for an ANN), best first."""
    done = trials[(trials["state"] == "COMPLETE") & trials["value"].notna()]
    if done.empty:
        return pd.DataFrame()
    names = param_names(trials)
    ascending = done["direction"].iloc[0] == "minimize"
    done = done.sort_values(["value", "number"], ascending=[ascending, True]).head(n)
    rows = []
    for row in done.itertuples(index=False):
        rec = {"trial": int(row.number), "value": float(row.value)}
        rec.update({p: row.params.get(p, np.nan) for p in names})
        rows.append(rec)
    out = pd.DataFrame(rows)
    keep = [c for c in out.columns if c in ("trial", "value") or out[c].notna().any()]
    return out[keep].reset_index(drop=True)


def importance_evaluator():
    """PED-ANOVA (Optuna's, no scikit-learn needed, unlike fANOVA), with ties
    ordered by name: Optuna orders them by set iteration, which changes from
    one process to the next, and the report's figures must not."""
    from optuna.importance import PedAnovaImportanceEvaluator

    class SortedPedAnova(PedAnovaImportanceEvaluator):
        def evaluate(self, study, params=None, *, target=None):
            out = super().evaluate(study, params, target=target)
            return dict(sorted(out.items(), key=lambda kv: (-kv[1], kv[0])))

    return SortedPedAnova()


def _figure(plot, *args, **kwargs):
    """An optuna matplotlib plot as its Figure (they return Axes, or an array
    of Axes), with Optuna's experimental-API warning silenced."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ax = plot(*args, **kwargs)
    ax = np.ravel(ax)[0] if isinstance(ax, np.ndarray) else ax
    legend = ax.get_legend()
    if legend is not None and len(legend.get_texts()) > LEGEND_MAX:
        legend.remove()
    fig = ax.get_figure()
    fig.set_size_inches(10, 5)
    fig.tight_layout()
    return fig


def section(b, trials: pd.DataFrame) -> None:
    """Append the search section to a report builder ``b`` (analysis.report's
    _Builder: heading / para / table / figure), one subsection per study."""
    import matplotlib.pyplot as plt
    import optuna.visualization.matplotlib as vis

    b.heading("Architecture search (Optuna)")
    for (sweep, name), rows in trials.groupby(["sweep", "study"], sort=True):
        rows = rows.reset_index(drop=True)
        if trials["study"].nunique() > 1 or trials["sweep"].nunique() > 1:
            b.heading(f"Study `{name}` ({sweep})", 3)
        counts = state_counts(rows)
        b.para(f"Study `{name}`: {len(rows)} trials, "
               + ", ".join(f"{n} {s.lower()}" for s, n in counts.items())
               + ". One trial = one job of the ledger (run ids start with `tNNNN.`); its value "
               "is the median evaluation return over the job's seeds; pruning (on the median "
               "training return over seeds, reported by the running job every "
               "`search.report_every` PPO updates) stops a trial early. Trials failed because "
               "a driver stopped count as `interrupted` and ran again as new trials.")
        best = best_trials(rows)
        if best.empty:
            b.para("No trial is complete yet, so there is no best trial or plot.")
            continue
        b.table(best, f"search_{name}_best", f"Study {name}: best {len(best)} complete trials "
                "(value = median evaluation return over seeds)",
                digits={"trial": 0, "value": 2, **param_digits(rows)})
        study = study_from_trials(rows)
        figs = [(vis.plot_optimization_history, f"search_{name}_history",
                 "Optimisation history: each complete trial's value and the best so far."),
                (vis.plot_intermediate_values, f"search_{name}_intermediate",
                 "Intermediate values: median training return over seeds at each reported PPO update, "
                 "the pruner's input (pruned trials stop early).")]
        for plot, fname, caption in figs:
            fig = _figure(plot, study)
            b.figure(fig, fname, f"Study {name}: {caption}")
            plt.close(fig)
        complete = [t for t in study.trials if t.state.name == "COMPLETE"]
        if len(complete) < 2:
            b.para("Parameter importances and parallel coordinates need two complete trials.")
            continue
        fig = _figure(vis.plot_param_importances, study, evaluator=importance_evaluator())
        b.figure(fig, f"search_{name}_importances", f"Study {name}: parameter importances "
                 "(PED-ANOVA: how much each parameter matters for reaching the best 10% of "
                 "values; conditional parameters such as decay over the trials that have them).")
        plt.close(fig)
        mixed = len({t.params.get("net") for t in complete}) > 1
        # The SNN's neuron parameters do not exist for other nets: across nets
        # only the shared axes, then the SNN trials with all of theirs.
        shared = [p for p in param_names(rows) if all(p in t.params for t in complete)]
        fig = _figure(vis.plot_parallel_coordinate, study, params=shared if mixed else None)
        b.figure(fig, f"search_{name}_parallel", f"Study {name}: parallel coordinates of the "
                 "complete trials (colour = value)" + (" over the parameters all nets share."
                                                       if mixed else "."))
        plt.close(fig)
        snn = study_from_trials(rows[rows["params"].map(lambda p: p.get("net") == "snn")])
        n_snn = sum(t.state.name == "COMPLETE" for t in snn.trials)
        if mixed and n_snn >= 2:
            fig = _figure(vis.plot_param_importances, snn, evaluator=importance_evaluator())
            b.figure(fig, f"search_{name}_snn_importances", f"Study {name}: parameter importances "
                     f"among the {n_snn} complete SNN trials, neuron parameters included "
                     "(PED-ANOVA).")
            plt.close(fig)
            fig = _figure(vis.plot_parallel_coordinate, snn)
            b.figure(fig, f"search_{name}_snn_parallel", f"Study {name}: parallel coordinates "
                     f"of the {n_snn} complete SNN trials, neuron parameters included.")
            plt.close(fig)
