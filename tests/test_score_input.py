"""motp-score input handling: every refusal names the first bad entry; splits; the command line
(table, one JSON line) and its fast start (no torch / MLflow / Hydra / pandas import)."""

from __future__ import annotations

import copy
import json
import subprocess
import sys

import pytest

from streammotp.evaluation import SplitError, SubmissionError, load_ground_truth, score
from streammotp.evaluation.cli import main
from streammotp.nusc.classes import TRACKING_CLASSES

pytestmark = pytest.mark.shared
VERSION = "v1.0-mini"


@pytest.fixture(scope="module")
def gt(mini_dataroot):
    return load_ground_truth(mini_dataroot, VERSION, "mini_val")


@pytest.fixture(scope="module")
def good(gt):
    """A valid submission: the filtered GT boxes re-submitted (recall must pass 0.1 for any TP to count)."""
    res = {}
    for sc in gt.scenes:
        for s in sc.samples:
            res[s.token] = [{"sample_token": s.token, "translation": xyz, "size": [2, 4, 1.5], "rotation": [1, 0, 0, 0],
                             "velocity": [0, 0], "tracking_id": inst, "tracking_name": TRACKING_CLASSES[c],
                             "tracking_score": 0.5} for inst, c, xyz in zip(s.instance, s.cls.tolist(), s.xyz.tolist())]
    return {"meta": {}, "results": res}


def _first(sub):
    return next(t for t, v in sub["results"].items() if v)


def _mut(fn):
    def apply(sub):
        sub = copy.deepcopy(sub)
        fn(sub, _first(sub))
        return sub
    return apply


BAD = {
    "unknown_token": (_mut(lambda s, t: s["results"].__setitem__("f" * 32, [])), "unknown sample token 'fff"),
    "missing_sample": (_mut(lambda s, t: s["results"].pop(t)), "of split 'mini_val' is missing"),
    "missing_field": (_mut(lambda s, t: s["results"][t][0].pop("velocity")), "box 0: missing field 'velocity'"),
    "missing_id": (_mut(lambda s, t: s["results"][t][0].pop("tracking_id")), "missing field 'tracking_id'"),
    "unknown_class": (_mut(lambda s, t: s["results"][t][0].__setitem__("tracking_name", "traffic_cone")),
                      "unknown tracking_name 'traffic_cone'"),
    "nan_translation": (_mut(lambda s, t: s["results"][t][0]["translation"].__setitem__(1, float("nan"))),
                        "'translation' contains NaN"),
    "nan_score": (_mut(lambda s, t: s["results"][t][0].__setitem__("tracking_score", float("nan"))),
                  "tracking_score is NaN"),
    "short_rotation": (_mut(lambda s, t: s["results"][t][0].__setitem__("rotation", [1, 0, 0])),
                       "'rotation' must be a list of 4 numbers"),
    "too_many_boxes": (_mut(lambda s, t: s["results"].__setitem__(t, [
        dict(s["results"][t][0], tracking_id=f"b{i}") for i in range(501)])), "has 501 boxes; at most 500"),
    "no_results": (lambda s: {"meta": {}}, "no field 'results'"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_submission_names_first_bad_entry(mini_dataroot, gt, good, case):
    make, message = BAD[case]
    with pytest.raises(SubmissionError, match=message.replace("(", r"\(")) as err:
        score(mini_dataroot, VERSION, "mini_val", make(good), gt=gt)
    if case not in ("no_results", "unknown_token"):
        assert _first(good) in str(err.value) or case == "missing_sample"


def test_nan_velocity_is_accepted_like_the_devkit(mini_dataroot, gt, good):
    sub = _mut(lambda s, t: s["results"][t][0].__setitem__("velocity", [float("nan"), 0.0]))(good)
    assert score(mini_dataroot, VERSION, "mini_val", sub, gt=gt)["tp"] > 0


def test_token_of_another_split_is_refused_for_predefined_splits(mini_dataroot, good):
    other = load_ground_truth(mini_dataroot, VERSION, "mini_train").sample_tokens[0]
    sub = copy.deepcopy(good)
    sub["results"][other] = []
    with pytest.raises(SubmissionError, match=f"{other}' is not in split 'mini_val'"):
        score(mini_dataroot, VERSION, "mini_val", sub)


def test_split_version_check_and_unknown_custom_split(mini_dataroot, good):
    with pytest.raises(SplitError, match="needs a version ending in 'trainval'"):
        score(mini_dataroot, VERSION, "val", good)
    with pytest.raises(SplitError, match="not predefined"):
        score(mini_dataroot, VERSION, "my_split", good)


def test_cli_table_json_and_errors(mini_dataroot, good, tmp_path, capsys):
    path = tmp_path / "r.json"
    path.write_text(json.dumps(good))
    args = ["--dataroot", str(mini_dataroot), "--version", VERSION, "--split", "mini_val", "--results", str(path)]
    assert main(args) == 0
    assert "amota" in capsys.readouterr().out
    assert main(args + ["--json"]) == 0
    line = capsys.readouterr().out.strip().splitlines()
    assert len(line) == 1
    m = json.loads(line[0])
    for k in ("amota", "amotp", "mota", "motar", "motp", "recall", "faf", "ids", "frag", "tp", "fp", "fn", "mt", "ml",
              "amota_car", "amota_pedestrian"):
        assert k in m
    assert m["amota_trailer"] is None  # no trailer GT: NaN, written as null
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"meta": {}, "results": {"nope": []}}))
    assert main(args[:-1] + [str(bad)]) == 2
    assert "unknown sample token 'nope'" in capsys.readouterr().err


@pytest.mark.slow
def test_command_starts_without_heavy_imports(mini_dataroot, good, tmp_path):
    """The installed ``motp-score`` process imports neither torch, MLflow, Hydra nor pandas."""
    path = tmp_path / "r.json"
    path.write_text(json.dumps(good))
    code = (
        "import sys, runpy\n"
        "sys.argv = ['motp-score', '--dataroot', sys.argv[1], '--version', 'v1.0-mini', '--split', 'mini_val',"
        " '--results', sys.argv[2], '--json']\n"
        "from streammotp.evaluation.cli import main\n"
        "rc = main()\n"
        "heavy = sorted({m.split('.')[0] for m in sys.modules} & {'torch', 'mlflow', 'hydra', 'pandas', 'nuscenes',"
        " 'sklearn', 'matplotlib'})\n"
        "print('HEAVY', heavy, rc)\n"
    )
    out = subprocess.run([sys.executable, "-c", code, str(mini_dataroot), str(path)], capture_output=True, text=True,
                         check=True).stdout
    assert "HEAVY [] 0" in out
