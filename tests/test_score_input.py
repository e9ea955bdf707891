"""motp-score input handling: every refusal names the first bad entry; splits; the command line
(table, one JSON line) and its fast start (no torch / MLflow / Hydra / pandas import). On the real mini
keyframes and on the synthetic dataroot (predefined ``val``: its official val scene names)."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from conftest import REAL_VARIANT, SYNTH_VERSION
from streammotp.evaluation import SplitError, SubmissionError, load_ground_truth, score
from streammotp.evaluation.cli import main
from streammotp.nusc.classes import TRACKING_CLASSES


@dataclass(frozen=True)
class Case:
    """A dataroot, its version, a predefined split it holds scenes of, another predefined split of the
    version, and a predefined split of another version with the version suffix it needs."""
    root: Path
    version: str
    split: str
    other: str
    wrong_version: str
    wrong_suffix: str


@pytest.fixture(scope="module", params=[pytest.param("mini", marks=REAL_VARIANT, id="nuscenes-mini"),
                                        pytest.param("synth", id="synthetic")])
def case(request) -> Case:
    if request.param == "mini":
        return Case(request.getfixturevalue("mini_dataroot"), "v1.0-mini", "mini_val", "mini_train", "val", "trainval")
    return Case(request.getfixturevalue("synth_dataroot"), SYNTH_VERSION, "val", "train", "mini_val", "mini")


@pytest.fixture(scope="module")
def gt(case):
    return load_ground_truth(case.root, case.version, case.split)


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
    "missing_sample": (_mut(lambda s, t: s["results"].pop(t)), "of split '{split}' is missing"),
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
    "string_number": (_mut(lambda s, t: s["results"][t][0]["translation"].__setitem__(0, "1.5")),
                      "'translation' must be a list of 3 numbers"),
    "bool_number": (_mut(lambda s, t: s["results"][t][0]["size"].__setitem__(2, True)),
                    "'size' must be a list of 3 numbers"),
    "too_many_boxes": (_mut(lambda s, t: s["results"].__setitem__(t, [
        dict(s["results"][t][0], tracking_id=f"b{i}") for i in range(501)])), "has 501 boxes; at most 500"),
    "no_results": (lambda s: {"meta": {}}, "no field 'results'"),
}


@pytest.mark.parametrize("bad", sorted(BAD))
def test_bad_submission_names_first_bad_entry(case, gt, good, bad):
    make, message = BAD[bad]
    with pytest.raises(SubmissionError, match=message.format(split=case.split).replace("(", r"\(")) as err:
        score(case.root, case.version, case.split, make(good), gt=gt)
    if bad not in ("no_results", "unknown_token"):
        assert _first(good) in str(err.value) or bad == "missing_sample"


def test_nan_velocity_is_accepted_like_the_devkit(case, gt, good):
    sub = _mut(lambda s, t: s["results"][t][0].__setitem__("velocity", [float("nan"), 0.0]))(good)
    assert score(case.root, case.version, case.split, sub, gt=gt)["tp"] > 0


def test_token_of_another_split_is_refused_for_predefined_splits(case, good):
    other = load_ground_truth(case.root, case.version, case.other).sample_tokens[0]
    sub = copy.deepcopy(good)
    sub["results"][other] = []
    with pytest.raises(SubmissionError, match=f"{other}' is not in split '{case.split}'"):
        score(case.root, case.version, case.split, sub)


def test_split_version_check_and_unknown_custom_split(case, good):
    with pytest.raises(SplitError, match=f"needs a version ending in '{case.wrong_suffix}'"):
        score(case.root, case.version, case.wrong_version, good)
    with pytest.raises(SplitError, match="not predefined"):
        score(case.root, case.version, "my_split", good)


def test_cli_table_json_and_errors(case, gt, good, tmp_path, capsys):
    path = tmp_path / "r.json"
    path.write_text(json.dumps(good))
    args = ["--dataroot", str(case.root), "--version", case.version, "--split", case.split, "--results", str(path)]
    assert main(args) == 0
    assert "amota" in capsys.readouterr().out
    assert main(args + ["--json"]) == 0
    line = capsys.readouterr().out.strip().splitlines()
    assert len(line) == 1
    m = json.loads(line[0])
    for k in ("amota", "amotp", "mota", "motar", "motp", "recall", "faf", "ids", "frag", "tp", "fp", "fn", "mt", "ml",
              "amota_car", "amota_pedestrian"):
        assert k in m
    without_gt = [c for i, c in enumerate(TRACKING_CLASSES) if not any((s.cls == i).any() for sc in gt.scenes
                                                                         for s in sc.samples)]
    assert without_gt and all(m[f"amota_{c}"] is None for c in without_gt)  # no GT: NaN, written as null
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"meta": {}, "results": {"nope": []}}))
    assert main(args[:-1] + [str(bad)]) == 2
    assert "unknown sample token 'nope'" in capsys.readouterr().err


@pytest.mark.slow
def test_command_starts_without_heavy_imports(case, good, tmp_path):
    """The installed ``motp-score`` process imports neither torch, MLflow, Hydra nor pandas."""
    path = tmp_path / "r.json"
    path.write_text(json.dumps(good))
    code = (
        "import sys, runpy\n"
        "sys.argv = ['motp-score', '--dataroot', sys.argv[1], '--version', sys.argv[3], '--split', sys.argv[4],"
        " '--results', sys.argv[2], '--json']\n"
        "from streammotp.evaluation.cli import main\n"
        "rc = main()\n"
        "heavy = sorted({m.split('.')[0] for m in sys.modules} & {'torch', 'mlflow', 'hydra', 'pandas', 'nuscenes',"
        " 'sklearn', 'matplotlib'})\n"
        "print('HEAVY', heavy, rc)\n"
    )
    out = subprocess.run([sys.executable, "-c", code, str(case.root), str(path), case.version, case.split],
                         capture_output=True, text=True, check=True).stdout
    assert "HEAVY [] 0" in out
