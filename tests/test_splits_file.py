"""``data.splits_file`` / ``--splits-file``: custom splits from a file outside the dataroot, read alike by
the frame reader, the evaluation path, ``motp-score``, ``tracking.tune`` and ``motp-data info``; bad
files are named. On the hand-made dataroot, with a twin on the real nuScenes-mini keyframes."""

import json
from pathlib import Path

import pytest

from data_fixtures import TINY_VERSION, tiny_dataroot, tiny_gt_det  # noqa: F401
from conftest import MINI_DATAROOT
from streammotp.data import DataError, load_frames
from streammotp.evaluation import cli as score_cli
from streammotp.tracking.config import EvalConfig
from streammotp.tracking.evaluate import evaluate_tracker, make_kalman_tracker

MEGVII = MINI_DATAROOT / "detections" / "megvii_mini_train.json"


def _splits_file(tmp_path: Path, splits: dict) -> Path:
    path = tmp_path / "elsewhere" / "my_splits.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(splits))
    return path


def _reader_and_scorer_agree(dataroot: Path, version: str, det: Path, splits_file: Path, split: str,
                             scenes: list[str], out: Path, capsys) -> None:
    data = {"dataroot": str(dataroot), "version": version, "train_split": split, "val_split": split,
            "splits_file": str(splits_file)}
    store = load_frames(data, det, None, splits=[split])
    assert [s.name for s in store.scenes] == scenes
    assert store.index["splits_file"] == str(splits_file.resolve())
    cfg = EvalConfig(kalman={"min_hits": 1}, predictions=False)
    metrics, files = evaluate_tracker(make_kalman_tracker(cfg), store, split, cfg, out)
    capsys.readouterr()
    rc = score_cli.main(["--dataroot", str(dataroot), "--version", version, "--split", split, "--results",
                         str(files["tracking"]), "--splits-file", str(splits_file), "--json"])
    scored = json.loads(capsys.readouterr().out)
    assert rc == 0 and scored["amota"] == pytest.approx(metrics["amota"]) and scored["tp"] == metrics["tp"]
    assert sum(len(v) for v in json.loads(Path(files["tracking"]).read_text())["results"].values()) > 0


def test_reader_and_scorer_read_the_same_splits_file(tiny_dataroot, tiny_gt_det, tmp_path, capsys):  # noqa: F811
    f = _splits_file(tmp_path, {"mine": ["scene-0002"]})
    _reader_and_scorer_agree(tiny_dataroot, TINY_VERSION, tiny_gt_det, f, "mine", ["scene-0002"], tmp_path / "o",
                             capsys)
    # the dataroot's own splits.json is not read once a splits file is given, and vice versa
    with pytest.raises(DataError, match="my_splits.json"):
        load_frames({"dataroot": str(tiny_dataroot), "version": TINY_VERSION, "train_split": "tiny_train",
                     "val_split": "tiny_train", "splits_file": str(f)}, tiny_gt_det, None, splits=["tiny_train"])
    rc = score_cli.main(["--dataroot", str(tiny_dataroot), "--version", TINY_VERSION, "--split", "mine",
                         "--results", str(tmp_path / "o" / "tracking_results.json")])
    err = capsys.readouterr().err
    assert rc == 2 and "unknown split 'mine'" in err and "splits.json" in err


def test_tune_and_info_take_the_splits_file(tiny_dataroot, tiny_gt_det, tmp_path, capsys):  # noqa: F811
    from streammotp.data.info import summarize
    from streammotp.tracking import tune

    f = _splits_file(tmp_path, {"mine": ["scene-0001", "scene-0002"]})
    assert summarize(tiny_dataroot, TINY_VERSION, splits_file=f)["splits"]["mine"]["scenes"] == 2
    out = tmp_path / "tune.json"
    rc = tune.main(["--dataroot", str(tiny_dataroot), "--version", TINY_VERSION, "--split", "mine", "--splits-file",
                    str(f), "--detections", str(tiny_gt_det), "--grid", '{"min_hits": [1]}', "--no-predictions",
                    "--out", str(out)])
    assert rc == 0 and json.loads(out.read_text())["rows"][0]["amota"] > 0.5


@pytest.mark.parametrize("content, message", [
    (None, "splits file not found"),
    ("{not json", "not valid JSON"),
    (json.dumps({"mini_val": ["scene-0001"]}), "predefined nuScenes split"),
    (json.dumps({"mine": "scene-0001"}), "must be a list of scene names"),
])
def test_bad_splits_files_are_named(tiny_dataroot, tiny_gt_det, tmp_path, capsys, content, message):  # noqa: F811
    f = tmp_path / "bad_splits.json"
    if content is not None:
        f.write_text(content)
    data = {"dataroot": str(tiny_dataroot), "version": TINY_VERSION, "train_split": "mine", "val_split": "mine",
            "splits_file": str(f)}
    with pytest.raises(DataError, match=message) as err:
        load_frames(data, tiny_gt_det, None, splits=["mine"])
    assert str(f) in str(err.value)
    rc = score_cli.main(["--dataroot", str(tiny_dataroot), "--version", TINY_VERSION, "--split", "mine",
                         "--results", str(tiny_gt_det), "--splits-file", str(f)])
    text = capsys.readouterr().err
    assert rc == 2 and message in text and str(f) in text


@pytest.mark.shared
@pytest.mark.synthetic_twin("test_reader_and_scorer_read_the_same_splits_file")
def test_real_mini_splits_file(mini_dataroot, tmp_path, capsys):
    """The real keyframes (read-only) with a fold of one mini_train scene and the real MEGVII detections."""
    if not MEGVII.is_file():
        pytest.skip(f"{MEGVII} is absent")
    f = _splits_file(tmp_path, {"one_scene": ["scene-0553"]})
    _reader_and_scorer_agree(mini_dataroot, "v1.0-mini", MEGVII, f, "one_scene", ["scene-0553"], tmp_path / "o", capsys)
