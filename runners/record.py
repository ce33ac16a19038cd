"""The result record: what one training run (one member seed of a job) reports.

Every trainer (runners/tasks.py) returns :class:`RunRecord` values, built by
:func:`member_records` and nowhere else; :func:`runners.run_group` hands them
to its caller as plain dicts (``RunRecord.to_dict``) with exactly the keys
:data:`RECORD_FIELDS`, the columns of docs/ledger.md's ``runs`` table.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Sequence

STATUSES = ("ok", "diverged")
"""A record's ``status``: trained to the end, or stopped by a non-finite loss or parameter."""


@dataclass
class RunRecord:
    """The result of one member seed (docs/ledger.md, table ``runs``)."""

    seed: int
    """The member's seed."""
    status: str
    """ok | diverged (:data:`STATUSES`)."""
    reason: str | None
    """Why the member diverged (one line); None when ok."""
    eval_return: float | None
    """RL: mean evaluation return of the final policy; None for tracking, for a
    diverged member and for a non-finite value."""
    eval_return_best: float | None
    """RL: the same evaluation of the best checkpoint (skrl's ``best_agent``);
    None without one. A member that diverged after its best checkpoint keeps it."""
    eval_loss: float | None
    """Tracking: mean validation MSE after the last epoch; None for RL and for a diverged member."""
    train_seconds: float
    """Training wall time of the whole job (its members train together)."""
    eval_seconds: float
    """Evaluation wall time of the whole job."""
    n_params: int
    """Parameters per member (weights, biases, log-std or learnable decays)."""
    device: str
    """torch device the job ran on."""
    metrics: dict[str, Any]
    """Other scalar results, per task (docs/ledger.md)."""
    curve: dict[str, list]
    """Equal-length lists, one entry per update (RL) or epoch (tracking)."""

    def to_dict(self) -> dict[str, Any]:
        """The plain dict a sweep stores: exactly the keys :data:`RECORD_FIELDS`."""
        return {name: getattr(self, name) for name in RECORD_FIELDS}


RECORD_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(RunRecord))
"""The keys of a record, in order: seed, status, reason, eval_return,
eval_return_best, eval_loss, train_seconds, eval_seconds, n_params, device,
metrics, curve."""


def finite_or_none(x: float | None) -> float | None:
    """x, or None where it is None, NaN or infinite (JSON and SQL have no NaN)."""
    return x if x is not None and math.isfinite(x) else None


def member_records(seeds: Sequence[int], ok: Sequence[bool], reasons: Sequence[str | None],
                   curve: dict[str, list[list]], metrics: Sequence[dict[str, Any]], *,
                   train_seconds: float, eval_seconds: float, n_params: int, device: str,
                   eval_return: Sequence[float] | None = None,
                   eval_return_best: Sequence[float | None] | None = None,
                   eval_loss: Sequence[float] | None = None) -> list[RunRecord]:
    """One record per member of a job, member m from entry m of each sequence.

    ok: [K] whether member m trained to the end (else ``reasons[m]`` says why);
    curve: key -> rows, each row a [K] list (one row per update or epoch);
    metrics: [K] dicts. The final scores ``eval_return`` and ``eval_loss`` [K]
    are kept for ok members only; ``eval_return_best`` [K] (None: no best
    checkpoint) is kept whatever the status. Non-finite scores become None.
    """
    records = []
    for m, seed in enumerate(seeds):
        records.append(RunRecord(
            seed=seed,
            status="ok" if ok[m] else "diverged",
            reason=None if ok[m] else reasons[m],
            eval_return=finite_or_none(eval_return[m]) if eval_return is not None and ok[m] else None,
            eval_return_best=finite_or_none(eval_return_best[m]) if eval_return_best is not None else None,
            eval_loss=finite_or_none(eval_loss[m]) if eval_loss is not None and ok[m] else None,
            train_seconds=train_seconds,
            eval_seconds=eval_seconds,
            n_params=n_params,
            device=device,
            metrics=metrics[m],
            curve={key: [row[m] for row in rows] for key, rows in curve.items()},
        ))
    return records
