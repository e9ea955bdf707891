"""Where runs are tracked and how a streammotp process talks to MLflow.

Small API shared by ``motp-train``, ``motp-eval`` and ``motp-runs``:

- ``resolve_store(root, tracking_uri=None) -> TrackingStore``: ``MLFLOW_TRACKING_URI`` wins, then
  an explicit URI (``logger.tracking_uri``), else the embedded default: a sqlite file at an absolute
  path ``<root>/mlflow.db`` plus the artifact folder ``<root>/mlartifacts`` (MLflow 3.18's own
  default is relative to the current directory and its plain folder store is refused).
- ``ui_command(store) -> str``: the literal ``mlflow ui ...`` command for the embedded store (127.0.0.1).
- ``connect(store) -> MlflowClient``: turns telemetry off, checks the store answers *now* (a clear
  ``TrackingUnreachable`` instead of retries that last hours), and re-roots an embedded store whose
  project folder was copied or moved (:func:`reroot_artifacts`).
- ``experiment_id(client, store, name)``: get or create an experiment (artifacts under the store's folder).
- ``flatten_config(cfg) -> {dotted.key: str}``: the resolved config as MLflow params.
- ``standard_tags(...)``: git commit + dirty flag, data/detection hashes, detector, sweep, host.
- ``RunLogger``: one run (create or resume), batched params/metrics/tags/artifacts, a heartbeat thread
  (tag ``streammotp.heartbeat`` = unix time every ``heartbeat_s`` <= 60 s, plus ``streammotp.pid`` and
  ``streammotp.host``) so a dead RUNNING run can be told from a live one (``heartbeat_age_s``).
  ``NullRunLogger`` has the same methods and does nothing (DDP ranks > 0).
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import shlex
import socket
import sqlite3
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from streammotp.cli_errors import InputError

TAG_HEARTBEAT = "streammotp.heartbeat"
TAG_PID = "streammotp.pid"
TAG_HOST = "streammotp.host"
TAG_GIT_COMMIT = "streammotp.git_commit"
TAG_GIT_DIRTY = "streammotp.git_dirty"
TAG_DATA_HASH = "streammotp.data_hash"
TAG_DETECTION_HASH = "streammotp.detection_hash"
TAG_DETECTOR = "streammotp.detector"
TAG_DETECTOR_VELOCITY = "streammotp.detector_velocity"  # known | unknown (a file whose every velocity is [0, 0])
TAG_SWEEP = "streammotp.sweep"
TAG_KIND = "streammotp.kind"  # train | eval
TAG_RESUMABLE = "streammotp.resumable"  # "true" when the run stopped early with a checkpoint to resume
TAG_CHECKPOINT = "streammotp.checkpoint"  # the run's checkpoint folder (file), relative to paths.root when inside it
TAG_END_REASON = "streammotp.end_reason"  # finished | time_limit | signal:SIGTERM | error:<type>
TAG_TRAIN_RUN = "streammotp.train_run_id"  # on eval runs: the training run evaluated
TAG_RESUMED_FROM = "streammotp.resumed_from"  # a new run from a checkpoint: {checkpoint, epoch, step, run_id}
TAG_INIT_FROM = "streammotp.init_from"  # fine-tuning: {"checkpoint", "run_id", "epoch", "step"} of the start weights
TAG_SOURCES = "streammotp.sources"  # data.sources: [{"dataroot", "version", "split", "detections", "weight", ...}]
# What tells runs apart (engine/run_identity.py): shown as motp-runs columns, compared by --best / --group-by
TAG_METHOD = "streammotp.method"  # streammotp | kalman
TAG_DATASET = "streammotp.dataset"  # the dataroot's folder name ("a+b" for training sources)
TAG_SPLIT = "streammotp.split"  # eval: the split scored; train: the split trained on
TAG_SETTING = "streammotp.setting"  # one_step | multi_step (eval.setting; on train runs: of their validation)
TAG_PRED_CLASSES = "streammotp.pred_classes"  # the class set the prediction metrics cover: all | vehicle | a,b
TAG_TP_RECALL = "streammotp.tp_recall"  # eval.tp_recall of the prediction metrics ("none": every matched detection)
TAG_RESUME = "streammotp.resume"  # streammotp.resume.<n>: {"from_epoch", "from_step", "changed": {key: [first, now]}}

HEARTBEAT_S = 30.0
DEAD_AFTER_S = 180.0  # a RUNNING run whose heartbeat is older than this is dead (missed >= 3 beats)

_MAX_PARAM_LEN = 6000
_MAX_TAG_LEN = 8000
_BATCH = 100
_ARTIFACT_COLUMNS = (("experiments", "artifact_location"), ("runs", "artifact_uri"), ("logged_models", "artifact_location"))

log = logging.getLogger(__name__)


class TrackingUnreachable(InputError, RuntimeError):
    """The tracking store cannot be used; raised at start, before any training."""


@dataclass(frozen=True)
class TrackingStore:
    """A tracking URI and, for the embedded store, the folder artifacts go to (None: server decides)."""

    tracking_uri: str
    artifact_root: str | None = None

    @property
    def is_embedded(self) -> bool:
        return self.tracking_uri.startswith("sqlite:")

    @property
    def db_path(self) -> Path | None:
        """The sqlite file of an embedded store; None for a server."""
        return Path(self.tracking_uri[len("sqlite:///"):]) if self.is_embedded else None


def resolve_store(root: str | Path, tracking_uri: str | None = None) -> TrackingStore:
    """``MLFLOW_TRACKING_URI`` > ``tracking_uri`` > sqlite at ``<root>/mlflow.db`` (absolute)."""
    uri = os.environ.get("MLFLOW_TRACKING_URI") or tracking_uri
    root = Path(root).expanduser().resolve()
    if uri:
        if uri.startswith("sqlite:///") and not uri.startswith("sqlite:////"):
            # A relative sqlite path would give every process its own store: make it absolute.
            uri = "sqlite:///" + str((Path.cwd() / uri[len("sqlite:///"):]).resolve())
        artifacts = None
        if uri.startswith("sqlite:"):
            artifacts = (Path(uri[len("sqlite:///"):]).parent / "mlartifacts").as_uri()
        return TrackingStore(uri, artifacts)
    return TrackingStore(f"sqlite:///{root / 'mlflow.db'}", (root / "mlartifacts").as_uri())


class NoStore(InputError, ValueError):
    """A command that only reads runs found no store where it looked (and must not create ``mlflow.db``)."""


def add_store_arguments(parser, use: str = "") -> None:
    """``--tracking-uri`` and ``--root`` of a command that reads runs (``motp-runs``, ``motp-viz --run``):
    where :func:`existing_store` looks; ``use`` ends the first help text (e.g. ``" for --run"``)."""
    parser.add_argument("--tracking-uri", help=f"MLflow URI{use} (default: MLFLOW_TRACKING_URI, else <root>/mlflow.db)")
    parser.add_argument("--root", default=os.environ.get("STREAMMOTP_HOME", "."),
                        help="project folder of the embedded store (default: STREAMMOTP_HOME, else the current folder)")


def existing_store(root: str | Path, tracking_uri: str | None = None) -> TrackingStore:
    """:func:`resolve_store`, refusing (:class:`NoStore`) an embedded store whose ``mlflow.db`` is not there:
    a query must not create one."""
    store = resolve_store(root, tracking_uri)
    if store.db_path is not None and not store.db_path.is_file():
        raise NoStore(f"no MLflow store at {store.db_path}; run from the project folder, or pass --root DIR, "
                      f"--tracking-uri URI or MLFLOW_TRACKING_URI")
    return store


def ui_command(store: TrackingStore, port: int = 5000) -> str | None:
    """The shell command that opens the embedded store's MLflow UI on 127.0.0.1 from any folder (``make ui``
    only works inside the clone); None for a tracking server, which serves its own UI."""
    if not store.is_embedded:
        return None
    cmd = [sys.executable, "-m", "mlflow", "ui", "--host", "127.0.0.1", "--port", str(port),
           "--backend-store-uri", store.tracking_uri]
    if store.artifact_root:
        cmd += ["--default-artifact-root", store.artifact_root]
    return shlex.join(cmd)


def _check_http(uri: str, timeout_s: float) -> None:
    url = uri.rstrip("/") + "/health"
    try:
        with urllib.request.urlopen(url, timeout=timeout_s) as response:
            if response.status != 200:
                raise TrackingUnreachable(f"MLflow server {uri} answered {response.status} on /health")
    except (urllib.error.URLError, OSError, TimeoutError) as err:
        raise TrackingUnreachable(
            f"MLflow tracking server {uri} is unreachable ({err}). Start it (e.g. `mlflow server --host "
            f"127.0.0.1 --port 5000`), fix MLFLOW_TRACKING_URI / logger.tracking_uri, or unset them to "
            f"use the embedded local store."
        ) from err


def connect(store: TrackingStore, timeout_s: float = 5.0):
    """Check the store works now and return an ``MlflowClient`` bound to it.

    Also disables telemetry and bounds the HTTP client's retries so a server that dies later fails
    within minutes, not hours. It does not call ``mlflow.set_tracking_uri``: in MLflow 3.18 that also
    exports ``MLFLOW_TRACKING_URI``, which would leak one store into every later resolution and child
    process. Use the returned client (explicit run ids), not the fluent API.
    """
    os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
    os.environ.setdefault("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "3")
    os.environ.setdefault("MLFLOW_HTTP_REQUEST_TIMEOUT", "30")
    uri = store.tracking_uri
    if uri.startswith(("http://", "https://")):
        _check_http(uri, timeout_s)
    elif uri.startswith("sqlite:"):
        db = Path(uri[len("sqlite:///"):])
        try:
            db.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise TrackingUnreachable(f"cannot create the folder of the MLflow store {db}: {err}") from err
        if not os.access(db.parent, os.W_OK):
            raise TrackingUnreachable(f"the MLflow store folder {db.parent} is not writable")
    from mlflow.tracking import MlflowClient

    # The first access of a fresh sqlite store creates its schema; two processes doing that at once (a
    # parallel sweep, two trainings started together) fail with "table experiments already exists".
    lock = contextlib.nullcontext()
    if uri.startswith("sqlite:"):
        import filelock

        lock = filelock.FileLock(uri[len("sqlite:///"):] + ".lock")
    with lock:
        client = MlflowClient(tracking_uri=uri)
        try:
            client.search_experiments(max_results=1)
        except Exception as err:  # noqa: BLE001 - any failure here means the store is unusable
            raise TrackingUnreachable(f"MLflow tracking store {uri} does not answer: {err}") from err
        if store.is_embedded and store.artifact_root:
            reroot_artifacts(Path(uri[len("sqlite:///"):]), store.artifact_root)
    return client


def reroot_artifacts(db: Path, artifact_root: str) -> list[str]:
    """Point the artifact locations an embedded store recorded in another folder at ``artifact_root``.

    The sqlite store records absolute ``file:`` locations, so after ``cp -a proj proj2`` the runs of
    ``proj2/mlflow.db`` would log into ``proj/mlartifacts``. An experiment made by :func:`experiment_id`
    lives at ``<folder>/mlartifacts/<name>``; where ``<folder>/mlartifacts`` is not this store's, that
    prefix is replaced in the locations of experiments, runs and logged models. Returns the old prefixes.
    """
    with contextlib.closing(sqlite3.connect(db, timeout=60)) as con, con:
        rows = con.execute("SELECT name, artifact_location FROM experiments").fetchall()
        moved = sorted({loc[:-len(name) - 1] for name, loc in rows
                        if loc and loc.startswith("file://") and loc.endswith(f"/mlartifacts/{name}")
                        and loc[:-len(name) - 1] != artifact_root})
        for old in moved:
            for table, column in _ARTIFACT_COLUMNS:
                con.execute(f"UPDATE {table} SET {column} = ? || substr({column}, ?) "
                            f"WHERE substr({column}, 1, ?) = ?", (artifact_root, len(old) + 1, len(old) + 1, old + "/"))
            log.info("MLflow store %s was made in another folder: artifact locations under %s now under %s",
                     db, old, artifact_root)
    return moved


def experiment_id(client, store: TrackingStore, name: str) -> str:
    """Id of experiment ``name``, created (with artifacts under the store's folder) when absent."""
    exp = client.get_experiment_by_name(name)
    if exp is not None:
        return exp.experiment_id
    location = f"{store.artifact_root}/{name}" if store.artifact_root else None
    try:
        return client.create_experiment(name, artifact_location=location)
    except Exception:  # noqa: BLE001 - another process created it first
        exp = client.get_experiment_by_name(name)
        if exp is None:
            raise
        return exp.experiment_id


def _param_value(value: Any) -> str:
    if isinstance(value, (list, tuple)):
        text = json.dumps(list(value), default=str)
    elif value is None:
        text = "None"
    else:
        text = str(value)
    return text if len(text) <= _MAX_PARAM_LEN else text[: _MAX_PARAM_LEN - 3] + "..."


def flatten_config(cfg: Mapping[str, Any], prefix: str = "", skip: Sequence[str] = ("hydra",)) -> dict[str, str]:
    """Nested mapping -> ``{"model.memory_len": "2", ...}``; lists become JSON text.

    A group chosen by name is also recorded under its group key when the group node carries a
    ``name`` field (e.g. ``detector.name`` -> ``detector``), so ``params.detector`` filters work.
    """
    out: dict[str, str] = {}
    for key, value in cfg.items():
        if not prefix and key in skip:
            continue
        full = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten_config(value, f"{full}.", skip))
            if not prefix and "name" in value and not isinstance(value["name"], Mapping):
                out.setdefault(full, _param_value(value["name"]))
        else:
            out[full] = _param_value(value)
    return out


def git_state(repo_dir: str | Path) -> tuple[str, bool]:
    """(commit sha or "unknown", dirty) of the checkout holding ``repo_dir``."""
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=repo_dir, capture_output=True, text=True,
                             timeout=10, check=True).stdout.strip()
        status = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=repo_dir,
                                capture_output=True, text=True, timeout=10, check=True).stdout
        return sha, bool(status.strip())
    except (OSError, subprocess.SubprocessError):
        return "unknown", False


def standard_tags(*, repo_dir: str | Path, data_hash: str | None = None, detection_hash: str | None = None,
                  detector: str | None = None, sweep: str | None = None, kind: str = "train",
                  velocity_known: bool | None = None) -> dict[str, str]:
    """Tags every streammotp run carries (values are strings; absent ones are left out)."""
    sha, dirty = git_state(repo_dir)
    tags = {TAG_GIT_COMMIT: sha, TAG_GIT_DIRTY: str(dirty).lower(), TAG_HOST: socket.gethostname(), TAG_KIND: kind}
    if velocity_known is not None:
        tags[TAG_DETECTOR_VELOCITY] = "known" if velocity_known else "unknown"
    for key, value in ((TAG_DATA_HASH, data_hash), (TAG_DETECTION_HASH, detection_hash),
                       (TAG_DETECTOR, detector), (TAG_SWEEP, sweep)):
        if value:
            tags[key] = str(value)
    return tags


def heartbeat_age_s(tags: Mapping[str, str], now: float | None = None) -> float:
    """Seconds since the run's last heartbeat (inf when it never had one)."""
    beat = tags.get(TAG_HEARTBEAT)
    if beat is None:
        return math.inf
    try:
        return (time.time() if now is None else now) - float(beat)
    except ValueError:
        return math.inf


def is_dead(status: str, tags: Mapping[str, str], now: float | None = None, dead_after_s: float = DEAD_AFTER_S) -> bool:
    """A RUNNING run whose process stopped beating (killed, crashed machine)."""
    return status == "RUNNING" and heartbeat_age_s(tags, now) > dead_after_s


class RunLogger:
    """One MLflow run driven through ``MlflowClient`` (explicit run id: safe with threads and resumes).

    ``RunLogger(client, experiment_id, run_name=..., tags=...)`` creates a run; ``run_id=...`` resumes
    an existing one (status back to RUNNING). ``close(status)`` stops the heartbeat and ends the run.
    """

    def __init__(self, client, experiment_id: str | None = None, *, run_id: str | None = None,
                 run_name: str | None = None, tags: Mapping[str, str] | None = None,
                 heartbeat_s: float = HEARTBEAT_S, parent_run_id: str | None = None):
        if not 0 < heartbeat_s <= 60:
            raise ValueError(f"heartbeat_s must be in (0, 60], got {heartbeat_s}")
        self.client = client
        tags = dict(tags or {})
        if parent_run_id:
            tags["mlflow.parentRunId"] = parent_run_id
        if run_id is None:
            if experiment_id is None:
                raise ValueError("RunLogger needs experiment_id to create a run")
            run = client.create_run(experiment_id, run_name=run_name, tags=tags)
            self.run_id = run.info.run_id
        else:
            run = client.get_run(run_id)  # raises a clear MlflowException for an unknown id
            self.run_id = run.info.run_id
            client.update_run(self.run_id, status="RUNNING")
            self.set_tags(tags)
        self.experiment_id = run.info.experiment_id
        self.artifact_uri = run.info.artifact_uri
        from mlflow.store.artifact.artifact_repository_registry import get_artifact_repository

        # Artifacts go where this store says: MLflow's own client caches a run's artifact folder per process by
        # run id alone, so after opening a project and then its copy it would log the copy's run into the original.
        self._artifacts = get_artifact_repository(self.artifact_uri, tracking_uri=client.tracking_uri)
        self._heartbeat_s = heartbeat_s
        self._stop = threading.Event()
        self.set_tags({TAG_PID: str(os.getpid()), TAG_HOST: socket.gethostname(), TAG_RESUMABLE: "false"})
        self._beat()
        self._thread = threading.Thread(target=self._beat_loop, name="mlflow-heartbeat", daemon=True)
        self._thread.start()

    def _beat(self) -> None:
        self.client.set_tag(self.run_id, TAG_HEARTBEAT, f"{time.time():.3f}")

    def _beat_loop(self) -> None:
        while not self._stop.wait(self._heartbeat_s):
            try:
                self._beat()
            except Exception:  # noqa: BLE001 - a missed beat must not kill training; the next one retries
                pass

    def log_params(self, params: Mapping[str, Any]) -> None:
        from mlflow.entities import Param

        items = [Param(k, _param_value(v)) for k, v in params.items()]
        for i in range(0, len(items), _BATCH):
            self.client.log_batch(self.run_id, params=items[i:i + _BATCH])

    def logged_params(self) -> dict[str, str]:
        return dict(self.client.get_run(self.run_id).data.params)

    def set_tags(self, tags: Mapping[str, Any]) -> None:
        from mlflow.entities import RunTag

        items = [RunTag(k, str(v)[:_MAX_TAG_LEN]) for k, v in tags.items()]
        for i in range(0, len(items), _BATCH):
            self.client.log_batch(self.run_id, tags=items[i:i + _BATCH])

    def log_metrics(self, metrics: Mapping[str, float], step: int) -> None:
        from mlflow.entities import Metric

        stamp = int(time.time() * 1000)
        items = [Metric(k, float(v), stamp, int(step)) for k, v in metrics.items()
                 if v is not None and math.isfinite(float(v))]
        for i in range(0, len(items), 1000):
            self.client.log_batch(self.run_id, metrics=items[i:i + 1000])

    def log_artifact(self, path: str | Path, artifact_path: str | None = None) -> None:
        self._artifacts.log_artifact(str(path), artifact_path)

    def log_artifacts(self, folder: str | Path, artifact_path: str | None = None) -> None:
        self._artifacts.log_artifacts(str(folder), artifact_path)

    def log_text(self, text: str, artifact_file: str) -> None:
        import posixpath
        import tempfile

        folder, name = posixpath.split(artifact_file)
        with tempfile.TemporaryDirectory() as tmp:
            (Path(tmp) / name).write_text(text, encoding="utf-8")
            self._artifacts.log_artifact(str(Path(tmp) / name), folder or None)

    def close(self, status: str = "FINISHED") -> None:
        """Stop the heartbeat and end the run (FINISHED, FAILED or KILLED)."""
        self._stop.set()
        self._thread.join(timeout=5)
        self.client.set_terminated(self.run_id, status=status)


class NullRunLogger:
    """Same interface as ``RunLogger``; does nothing (ranks other than 0, ``logger=none``)."""

    run_id: str | None = None
    artifact_uri: str | None = None

    def __init__(self, run_id: str | None = None):
        self.run_id = run_id

    def log_params(self, params: Mapping[str, Any]) -> None: ...
    def logged_params(self) -> dict[str, str]: return {}
    def set_tags(self, tags: Mapping[str, Any]) -> None: ...
    def log_metrics(self, metrics: Mapping[str, float], step: int) -> None: ...
    def log_artifact(self, path: str | Path, artifact_path: str | None = None) -> None: ...
    def log_artifacts(self, folder: str | Path, artifact_path: str | None = None) -> None: ...
    def log_text(self, text: str, artifact_file: str) -> None: ...
    def close(self, status: str = "FINISHED") -> None: ...
