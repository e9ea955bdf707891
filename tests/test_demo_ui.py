"""The demo's last line is a command that opens its own store from any folder (``make ui`` works only
inside the clone): the interpreter that ran the demo, 127.0.0.1, and the store and artifact folder of
the demo's project, quoted."""

from __future__ import annotations

import re
import shlex
import sys

import pytest
from omegaconf import OmegaConf

from streammotp.demo import ui_hint
from streammotp.engine import mlflow_store as ms


@pytest.mark.slow  # a fresh sqlite store: its schema migration takes most of it
def test_printed_mlflow_ui_command_opens_the_demo_store_from_anywhere(tmp_path, monkeypatch):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    root = tmp_path / "my project"  # a space: the command must quote its paths
    root.mkdir()
    store = ms.resolve_store(root)
    client = ms.connect(store)
    run = ms.RunLogger(client, ms.experiment_id(client, store, "streammotp"), run_name="demo", heartbeat_s=60)
    run.close("FINISHED")
    cfg = OmegaConf.create({"paths": {"root": str(root)}, "logger": {"tracking_uri": None, "experiment": "streammotp"}})

    hint = ui_hint(cfg, run.run_id)
    command = re.search(r"run `([^`]+)` and open http://127\.0\.0\.1:5000", hint)
    assert command and run.run_id in hint, hint
    args = shlex.split(command.group(1))
    assert args[:4] == [sys.executable, "-m", "mlflow", "ui"], args
    assert args[args.index("--host") + 1] == "127.0.0.1" and args[args.index("--port") + 1] == "5000"
    assert args[args.index("--default-artifact-root") + 1] == (root / "mlartifacts").as_uri()
    monkeypatch.chdir(tmp_path)  # elsewhere: the store the command names is still the demo's
    from mlflow import MlflowClient

    served = MlflowClient(tracking_uri=args[args.index("--backend-store-uri") + 1])
    assert served.get_run(run.run_id).info.run_name == "demo"
    assert not (tmp_path / "mlflow.db").exists()


def test_a_tracking_server_is_named_not_a_ui_command(monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "http://127.0.0.1:5999")
    cfg = OmegaConf.create({"paths": {"root": "/x"}, "logger": {"tracking_uri": None, "experiment": "e"}})
    assert ui_hint(cfg, "abc").endswith("open http://127.0.0.1:5999")
