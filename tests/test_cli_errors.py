"""The commands as a new user meets them: ``--help`` works, input a command cannot use is one line on
stderr with exit code 2 and no traceback, and a command that fails before it starts leaves nothing behind
(no run folder, no ``mlflow.db``, no cache)."""

from __future__ import annotations

import importlib
import logging
import sys
from pathlib import Path

import pytest

from data_fixtures import TINY_TRAIN, TINY_VAL, TINY_VERSION, tiny_dataroot, tiny_gt_det  # noqa: F401

COMMANDS = {  # pyproject's [project.scripts]: the functions its console scripts call
    "motp-data": "streammotp.data.cli", "motp-train": "streammotp.train", "motp-eval": "streammotp.evaluate",
    "motp-score": "streammotp.evaluation.cli", "motp-runs": "streammotp.experiments.runs_cli",
    "motp-viz": "streammotp.viz.cli",
}


@pytest.fixture
def command(monkeypatch, capsys):
    """``command(name, args, folder)``: the console script ``name`` run in this process from ``folder``
    (the project folder: STREAMMOTP_HOME); (exit code, stdout, stderr)."""
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)

    def run(name: str, args: list[str], folder: Path) -> tuple[int, str, str]:
        monkeypatch.chdir(folder)
        monkeypatch.setenv("STREAMMOTP_HOME", str(folder))
        monkeypatch.setattr(sys, "argv", [name, *args])
        try:
            code = importlib.import_module(COMMANDS[name]).main()
        except SystemExit as done:
            code = done.code
        out = capsys.readouterr()
        return code or 0, out.out, out.err
    return run


def _one_line_error(result: tuple[int, str, str], prog: str) -> str:
    code, out, err = result
    assert code == 2, (code, out[-2000:], err[-4000:])
    assert "Traceback" not in out + err, err[-4000:]
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{prog}: error: "), err[-4000:]
    return lines[0]


def test_help_of_every_command(command, tmp_path):
    helps = {}
    for name in COMMANDS:
        code, helps[name], err = command(name, ["--help"], tmp_path)
        assert code == 0 and "Traceback" not in helps[name] + err, (name, err[-3000:])
        assert name in helps[name], (name, helps[name][:500])
    for name in ("motp-train", "motp-eval"):  # the usage, then the config groups and their options
        assert helps[name].startswith(f"``{name}``") and "--debug" in helps[name]
        assert "  model: streammotp, streammotp_deep" in helps[name] and "--cfg job" in helps[name]
    assert list(tmp_path.iterdir()) == []


def test_a_command_that_cannot_start_says_why_in_one_line_and_builds_nothing(  # noqa: F811
        command, tmp_path, tiny_dataroot, tiny_gt_det):
    tiny = ["data=nuscenes", f"data.dataroot={tiny_dataroot}", f"data.version={TINY_VERSION}",
            f"data.train_split={TINY_TRAIN}", f"data.val_split={TINY_VAL}", "detector=json",
            f"detector.path={tiny_gt_det}"]
    cases = {
        "no-dataset": ("motp-train", []),
        "bad-type": ("motp-train", [*tiny, "model.dim=abc"]),
        "no-checkpoint": ("motp-eval", ["ckpt=deadbeef"]),
        "bad-setting": ("motp-eval", [*tiny, "baseline=kalman", "eval.setting=two_step"]),
        "bad-gate": ("motp-eval", [*tiny, "baseline=kalman", "eval.kalman.match_distance=wide"]),
    }
    lines = {}
    for case, (name, args) in cases.items():
        folder = tmp_path / case
        folder.mkdir()
        lines[case] = _one_line_error(command(name, args, folder), name)
        # no runs/<date>/<time>, mlflow.db, .cache, or anything else
        assert list(folder.iterdir()) == [], (case, sorted(p.name for p in folder.iterdir()))
    synth = tmp_path / "no-dataset" / "data" / "synth"
    assert f"no dataset at {synth}" in lines["no-dataset"]
    assert f"run `motp-data synth out={synth}`" in lines["no-dataset"]
    assert "model.dim='abc': expected an integer" in lines["bad-type"]
    assert "ckpt=deadbeef" in lines["no-checkpoint"] and "mlflow.db" in lines["no-checkpoint"]
    assert "eval.setting='two_step'" in lines["bad-setting"] and "'one_step', 'multi_step'" in lines["bad-setting"]
    assert "eval.kalman.match_distance='wide': expected a number or {class: number}" in lines["bad-gate"]


def test_a_value_of_the_wrong_type_is_refused_by_its_key():
    from streammotp.data.config import data_config
    from streammotp.data.errors import DataError

    base = {"dataroot": "/d"}
    for value in ({"max_objects": None}, {"min_score": 1}, {"tracklets": {"mode": "tracker", "fp_score": 0.5}}):
        data_config({**base, **value})
    for value, key in (({"slice_len": 3.5}, "data.slice_len=3.5: expected an integer"),
                       ({"slice_len": True}, "data.slice_len=True: expected an integer"),
                       ({"max_objects": "eight"}, "data.max_objects='eight': expected an integer or null"),
                       ({"tracklets": {"max_age": "x"}}, "data.tracklets.max_age='x': expected an integer"),
                       ({"slice_lenght": 3}, "unknown config key data.slice_lenght; known: [")):
        with pytest.raises(DataError, match=key.replace("(", r"\(").replace(".", r"\.").replace("[", r"\[")):
            data_config({**base, **value})


def test_viz_names_the_missing_file_or_store(tmp_path, capsys):
    from streammotp.viz import cli

    assert cli.main(["--results", str(tmp_path / "nothere.json")]) == 2
    assert capsys.readouterr().err == f"motp-viz: error: --results {tmp_path / 'nothere.json'}: no such file\n"
    assert cli.main(["--run", "deadbeef", "--root", str(tmp_path), "--out", str(tmp_path / "figs")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("motp-viz: error: --run deadbeef: no MLflow store at") and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []  # no mlflow.db made to find no run in


def _as_hydra_job(output_dir: Path) -> None:
    """This process as the Hydra job ``train`` writing to ``output_dir``, as ``hydra.main`` sets it up."""
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import read_write

    from streammotp.hydra_app import compose

    cfg = compose(job_name="train", return_hydra_config=True)
    with read_write(cfg):
        cfg.hydra.runtime.output_dir = str(output_dir)
    HydraConfig.instance().set_config(cfg)


def test_resume_in_its_own_folder_leaves_no_hydra_folder(tmp_path):
    """The folder Hydra made for a resume that continues in the run's own folder goes, and the resume's
    log continues in the run's ``train.log``; a folder the run wrote to stays."""
    from hydra.core.hydra_config import HydraConfig

    from streammotp.hydra_app import leave_output_dir

    fresh, own = tmp_path / "runs" / "2026-01-01" / "12-00-00", tmp_path / "runs" / "earlier"
    (fresh / ".hydra").mkdir(parents=True)
    own.mkdir()
    (own / "train.log").write_text("epoch 1\n")
    (own / "last.pt").write_bytes(b"")
    handler = logging.FileHandler(fresh / "train.log")
    root_logger = logging.getLogger()
    root_logger.addHandler(handler)
    log = logging.getLogger("streammotp.test_cli_errors")
    try:
        _as_hydra_job(fresh)
        log.warning("resuming")
        leave_output_dir(tmp_path, move_log_to=own)
        log.warning("epoch 2")
        assert not (tmp_path / "runs" / "2026-01-01").exists() and (tmp_path / "runs").is_dir()
        assert (own / "train.log").read_text().splitlines() == ["epoch 1", "resuming", "epoch 2"]
        _as_hydra_job(own)
        leave_output_dir(tmp_path)  # a folder holding more than Hydra's files is the run's: kept
        assert sorted(p.name for p in own.iterdir()) == ["last.pt", "train.log"]
    finally:
        root_logger.removeHandler(handler)
        handler.close()
        HydraConfig.instance().cfg = None
