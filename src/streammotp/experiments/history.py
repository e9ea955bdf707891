"""Reading experiment history from MLflow: runs as plain records with an honest status.

MLflow only knows what a process told it: a process killed with SIGKILL (or a lost SLURM node)
leaves its run RUNNING forever. The training engine refreshes the tag ``streammotp.heartbeat``
(unix time) at least every 60 s and records ``streammotp.pid`` / ``streammotp.host``; a RUNNING run
whose heartbeat is stale, or whose process is gone on this host, is reported as ``dead``.

MLflow params cannot change, so a resumed run with edited settings records them in its tags
``streammotp.resume.<n>`` (``{"changed": {key: [first, now]}}``, each against the first values): a
record's ``params`` are the values now in force and ``changed`` names the edited ones.
"""

from __future__ import annotations

import json
import os
import re
import socket
import time
from dataclasses import dataclass, field
from typing import Any, Iterable

from streammotp.engine.mlflow_store import DEAD_AFTER_S as DEFAULT_STALE_AFTER_S
from streammotp.engine.mlflow_store import TAG_HOST as HOST_TAG
from streammotp.engine.mlflow_store import TAG_PID as PID_TAG
from streammotp.engine import mlflow_store as ms
from streammotp.engine.mlflow_store import heartbeat_age_s

IDENTITY = {"method": ms.TAG_METHOD, "dataset": ms.TAG_DATASET, "split": ms.TAG_SPLIT, "setting": ms.TAG_SETTING,
            "detector": ms.TAG_DETECTOR, "classes": ms.TAG_PRED_CLASSES, "tp_recall": ms.TAG_TP_RECALL}
"""What a run computed on (``engine/run_identity.py``): short name -> tag; motp-runs columns and keys."""

_RESUME_TAG = re.compile(rf"^{re.escape(ms.TAG_RESUME)}\.(\d+)$")

RESULT_STATUSES = ("finished",)
"""Only these statuses may contribute values to a table: everything else is shown, never averaged."""


@dataclass
class RunRecord:
    """One MLflow run, flattened. ``status`` is the effective status (``dead`` added to MLflow's)."""

    run_id: str
    experiment: str
    name: str
    status: str
    mlflow_status: str
    start_time: float | None
    end_time: float | None
    params: dict[str, str] = field(default_factory=dict)
    metrics: dict[str, float] = field(default_factory=dict)
    tags: dict[str, str] = field(default_factory=dict)
    artifact_uri: str = ""
    changed: dict[str, list[str]] = field(default_factory=dict)

    def value(self, key: str) -> str | None:
        """A setting of the run: ``params.X`` / ``tags.X`` explicitly, else a param, else an identity name
        (``dataset``, ...: :data:`IDENTITY`), else a tag."""
        if key.startswith("params."):
            return self.params.get(key[7:])
        if key.startswith("tags."):
            return self.tags.get(key[5:])
        if key in self.params:
            return self.params[key]
        if key in IDENTITY:
            return self.tags.get(IDENTITY[key])
        return self.tags.get(key)

    def keys(self) -> set[str]:
        """Every key :meth:`value` answers for this run."""
        return ({*self.params, *(f"params.{k}" for k in self.params), *self.tags, *(f"tags.{k}" for k in self.tags)}
                | {k for k, tag in IDENTITY.items() if tag in self.tags})

    @property
    def is_result(self) -> bool:
        return self.status in RESULT_STATUSES


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def effective_status(
    mlflow_status: str,
    tags: dict[str, str],
    *,
    now: float | None = None,
    stale_after_s: float = DEFAULT_STALE_AFTER_S,
    this_host: str | None = None,
) -> str:
    """``finished | failed | killed | scheduled | running | dead`` for a run's MLflow status and tags.

    A RUNNING run is ``dead`` when its heartbeat is older than ``stale_after_s``, or when it ran on
    this host and its pid no longer exists. A RUNNING run without any heartbeat tag is judged by its
    pid when it ran here, and otherwise stays ``running`` (nothing proves it dead).
    """
    status = mlflow_status.lower()
    if status != "running":
        return status
    now = time.time() if now is None else now
    host = socket.gethostname() if this_host is None else this_host
    age = heartbeat_age_s(tags, now)
    if age != float("inf") and age > stale_after_s:
        return "dead"
    pid = tags.get(PID_TAG)
    if pid is not None and tags.get(HOST_TAG) == host:
        try:
            if not _pid_alive(int(pid)):
                return "dead"
        except ValueError:
            pass
    return "running"


def resume_changes(tags: dict[str, str]) -> dict[str, list[str]]:
    """``{key: [first value, value now]}`` from the newest ``streammotp.resume.<n>`` tag (each holds every
    change against the first values, so the newest alone is the state now)."""
    latest = max((int(m.group(1)) for m in map(_RESUME_TAG.match, tags) if m), default=None)
    if latest is None:
        return {}
    try:
        changed = json.loads(tags[f"{ms.TAG_RESUME}.{latest}"]).get("changed") or {}
    except (ValueError, AttributeError):
        return {}
    return {str(k): [str(v[0]), str(v[1])] for k, v in changed.items() if isinstance(v, list) and len(v) == 2}


def to_record(run: Any, experiment_name: str, **status_kw: Any) -> RunRecord:
    """A RunRecord from an ``mlflow.entities.Run`` (params as now in force after resumes)."""
    info, data = run.info, run.data
    changed = resume_changes(data.tags)
    return RunRecord(
        run_id=info.run_id,
        experiment=experiment_name,
        name=info.run_name or "",
        status=effective_status(info.status, data.tags, **status_kw),
        mlflow_status=info.status,
        start_time=info.start_time / 1000.0 if info.start_time else None,
        end_time=info.end_time / 1000.0 if info.end_time else None,
        params={**data.params, **{k: now for k, (_, now) in changed.items()}},
        metrics=dict(data.metrics),
        tags=dict(data.tags),
        artifact_uri=info.artifact_uri or "",
        changed=changed,
    )


def search(
    client: Any,
    *,
    experiments: Iterable[str] | None = None,
    filter_string: str = "",
    order_by: list[str] | None = None,
    max_results: int = 5000,
    stale_after_s: float = DEFAULT_STALE_AFTER_S,
) -> list[RunRecord]:
    """Runs of the named experiments (all when None) matching an MLflow filter string.

    Raises ValueError naming an experiment that does not exist.
    """
    if experiments:
        exps = []
        for name in experiments:
            exp = client.get_experiment_by_name(name)
            if exp is None:
                known = sorted(e.name for e in client.search_experiments())
                raise ValueError(f"no MLflow experiment named {name!r}; known: {known}")
            exps.append(exp)
    else:
        exps = list(client.search_experiments())
    if not exps:
        return []
    names = {e.experiment_id: e.name for e in exps}
    records: list[RunRecord] = []
    token = None
    while True:
        page = client.search_runs(
            experiment_ids=list(names),
            filter_string=filter_string,
            order_by=order_by or ["attributes.start_time DESC"],
            max_results=min(max_results - len(records), 1000),
            page_token=token,
        )
        now = time.time()
        for run in page:
            records.append(to_record(run, names[run.info.experiment_id], now=now, stale_after_s=stale_after_s))
        token = page.token
        if not token or len(records) >= max_results:
            return records
