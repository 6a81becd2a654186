"""What a batch reports: a record per recipe, the workers' stats, the whole result (``batch --report``)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal


@dataclass(frozen=True, kw_only=True)
class BatchRecord:
    """What became of one recipe of a batch: written (``outcome`` "ok") or failed, with its one-line ``reason``.

    ``to_json()`` is the recipe's entry in ``batch --report`` (a failed one has a reason and no
    warnings; a written one the reverse). ``seconds`` and ``worker`` are None for a recipe whose
    worker died (nothing measured them).
    """

    recipe: str  # stage:/Prim (or the stage, for one that could not be read)
    output: str | None
    outcome: Literal["ok", "failed"]
    seconds: float | None
    worker: str | None  # the Dask worker's address, "local" outside one, "scheduler" for a recipe never scheduled
    reason: str | None = None  # failed: the one line saying why
    cached_training: bool = False  # ok: the worker had this training set prepared already
    warnings: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return self.outcome == "ok"

    def to_json(self) -> dict[str, Any]:
        head: dict[str, Any] = {"recipe": self.recipe, "output": self.output, "outcome": self.outcome}
        if not self.ok:
            return head | {"reason": self.reason, "seconds": self.seconds, "worker": self.worker}
        return head | {
            "seconds": self.seconds,
            "worker": self.worker,
            "cached_training": self.cached_training,
            "warnings": list(self.warnings),
            "notes": list(self.notes),
        }


class RecipeFailed(Exception):
    """A recipe that could not be converted; ``record`` says which, where and why (args = (record,), so it
    pickles across Dask as it is)."""

    def __init__(self, record: BatchRecord):
        super().__init__(record)

    @property
    def record(self) -> BatchRecord:
        return self.args[0]

    @property
    def reason(self) -> str:
        return self.record.reason or ""

    def __str__(self) -> str:
        return self.reason


def failure(reason: str, recipe: str, output: str | None, seconds: float | None, worker: str | None) -> BatchRecord:
    """The record of a recipe that failed, ``reason`` its one line."""
    return BatchRecord(recipe=recipe, output=output, outcome="failed", reason=reason, seconds=seconds, worker=worker)


@dataclass(frozen=True)
class WorkerStats:
    """What one worker process of the local cluster used."""

    peak_rss_mb: float  # its peak resident memory

    def to_json(self) -> dict[str, Any]:
        return {"peak_rss_mb": self.peak_rss_mb}


@dataclass
class BatchResult:
    """What ``run_batch`` did: a record per recipe, in the order they finished; ``to_json()`` is
    ``batch --report``."""

    records: list[BatchRecord]
    workers: Mapping[str, WorkerStats]  # {worker address: its stats}; empty on a farm's scheduler
    dashboard: str | None

    @property
    def failed(self) -> list[BatchRecord]:
        return [r for r in self.records if not r.ok]

    def to_json(self) -> dict[str, Any]:
        return {
            "recipes": [r.to_json() for r in self.records],
            "workers": {k: w.to_json() for k, w in self.workers.items()},
            "dashboard": self.dashboard,
        }
