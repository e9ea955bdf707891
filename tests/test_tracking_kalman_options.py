"""The Kalman options for detectors without velocities, on hand-made boxes: BEV GIoU (values, the
candidate bound), Mahalanobis distance, association that survives a track born without velocity,
two-stage matching, their config checks, and the folds command on a hand-made dataroot."""

import json

import numpy as np
import pytest

from data_fixtures import TINY_VERSION, tiny_dataroot, tiny_gt_det  # noqa: F401
from streammotp.config_types import build
from streammotp.nusc.classes import TRACKING_CLASSES
from streammotp.tracking.association import giou, giou_candidates, mahalanobis
from streammotp.tracking.boxes import Detections
from streammotp.tracking.kalman import KalmanConfig, KalmanTracker

CAR = TRACKING_CLASSES.index("car")
WL_CAR = (1.9, 4.5)


def _boxes(xy, yaw=0.0, wl=WL_CAR):
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    n = len(xy)
    return xy, np.tile(np.asarray(wl, np.float64), (n, 1)), np.full(n, float(yaw))


def _dets(xy, score=0.9, yaw=0.0):
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    n = len(xy)
    xyz = np.concatenate([xy, np.ones((n, 1))], axis=1)
    wlh = np.tile(np.array([*WL_CAR, 1.6], np.float32), (n, 1))
    return Detections(xyz, wlh, np.full(n, yaw), np.full((n, 2), np.nan, np.float32), np.full(n, CAR, np.int64),
                      np.broadcast_to(np.asarray(score, np.float32), (n,)).copy(), np.arange(n))


def test_giou_known_values():
    a = _boxes([[0.0, 0.0]], wl=(1.0, 1.0))
    same = giou(*a, *a)
    touching = giou(*a, *_boxes([[1.0, 0.0]], wl=(1.0, 1.0)))  # IoU 0, hull = union: 0
    half = giou(*a, *_boxes([[0.5, 0.0]], wl=(1.0, 1.0)))  # I 0.5, U 1.5, hull 1.5: 1/3
    apart = giou(*a, *_boxes([[2.0, 0.0]], wl=(1.0, 1.0)))  # U 2, hull 3: -1/3
    rotated = giou(*a, *_boxes([[0.0, 0.0]], yaw=np.pi / 4, wl=(1.0, 1.0)))  # octagon 2(sqrt2 - 1)
    inter = 2 * (np.sqrt(2) - 1)
    assert np.allclose([same[0, 0], touching[0, 0], half[0, 0], apart[0, 0]], [1.0, 0.0, 1 / 3, -1 / 3])
    # the hull of a square and its 45-degree turn is the regular octagon of circumradius sqrt(2)/2
    octagon = 2 * np.sqrt(2) * (np.sqrt(2) / 2) ** 2
    assert rotated[0, 0] == pytest.approx(inter / (2 - inter) - (octagon - (2 - inter)) / octagon, abs=1e-9)
    # a car length (4.5 m) along its heading: still GIoU -0.05 > -0.5
    car = giou(*_boxes([[0.0, 0.0]]), *_boxes([[5.0, 0.0]]))
    assert car[0, 0] == pytest.approx(17.1 / 18.05 - 1, abs=1e-9)


def test_giou_candidates_never_drop_a_pair_above_the_gate():
    rng = np.random.default_rng(0)
    a_xy, b_xy = rng.uniform(-15, 15, (40, 2)), rng.uniform(-15, 15, (50, 2))
    a_wl, b_wl = rng.uniform(0.5, 5.0, (40, 2)), rng.uniform(0.5, 5.0, (50, 2))
    a_yaw, b_yaw = rng.uniform(-np.pi, np.pi, 40), rng.uniform(-np.pi, np.pi, 50)
    full = giou(a_xy, a_wl, a_yaw, b_xy, b_wl, b_yaw)
    for g in (-0.8, -0.5, 0.0):
        cand = giou_candidates(a_xy, a_wl, b_xy, b_wl, np.full(40, g))
        assert not ((full > g) & ~cand).any()
        assert cand.mean() < 1.0  # the bound does prune
        assert np.array_equal(giou(a_xy, a_wl, a_yaw, b_xy, b_wl, b_yaw, cand)[cand], full[cand])


def test_mahalanobis_is_distance_in_sigmas():
    cov = np.array([[[4.0, 0.0], [0.0, 1.0]]])
    d = mahalanobis(np.zeros((1, 2)), cov, np.array([[2.0, 0.0], [0.0, 3.0], [2.0, 1.0]]))
    assert np.allclose(d, [[1.0, 3.0, np.sqrt(2.0)]])


def _kalman(values: dict) -> KalmanConfig:
    return build(KalmanConfig, values, "eval.kalman")


def _ids(cfg: KalmanConfig, speed: float, frames: int = 8) -> list[int]:
    """Track ids given to one car driving at ``speed`` (m/s) whose detector reports no velocity (NaN)."""
    trk = KalmanTracker(cfg)
    ids = []
    for f in range(frames):
        out = trk.step(_dets([[speed * 0.5 * f, 0.0]]), 0.5 * f)
        ids.append(int(out.track_id[0]))
    return ids


@pytest.mark.parametrize("association", ["giou_bev", "mahalanobis"])
def test_a_track_born_without_velocity_keeps_its_id(association):
    base = dict(min_hits=1, max_age=2, birth_score=0.1, match_distance=2.0)
    assert len(set(_ids(_kalman({**base, "association": "center"}), 10.0))) > 1  # 5 m jumps: lost
    assert len(set(_ids(_kalman({**base, "association": association}), 10.0))) == 1


def test_unknown_velocity_speed_widens_only_a_young_track_without_velocity():
    """Centre gate 2 m, car at 10 m/s (5 m per frame): widened by 8 m/s x 0.5 s the first match holds, and
    from then on the track's own velocity carries it; a car jumping 5 m *with* a known velocity of 0 (a
    second object) is not caught by the widening."""
    base = dict(min_hits=1, max_age=2, birth_score=0.1, match_distance=2.0, association="center")
    assert len(set(_ids(_kalman({**base, "unknown_velocity_speed": 8.0}), 10.0))) == 1
    assert len(set(_ids(_kalman({**base, "unknown_velocity_speed": {"car": 4.0}}), 10.0))) > 1
    trk = KalmanTracker(_kalman({**base, "unknown_velocity_speed": 8.0}))
    d0 = _dets([[0.0, 0.0]])
    d0.vel[:] = 0.0  # a detector with velocities: this track's velocity is known (standing)
    a = trk.step(d0, 0.0)
    b = trk.step(_dets([[5.0, 0.0]]), 0.5)
    assert int(a.track_id[0]) != int(b.track_id[0])


def test_second_stage_keeps_a_weak_duplicate_off_the_track():
    """A track, then a confident detection 1.0 m ahead and a weak one 0.3 m ahead: one Hungarian pass takes
    the nearer weak box; with two stages the confident box continues the track and the weak one is left."""
    def run(second):
        trk = KalmanTracker(_kalman({"min_hits": 1, "birth_score": 0.5, "second_stage_score": second}))
        trk.step(_dets([[0.0, 0.0]]), 0.0)
        out = trk.step(_dets([[1.0, 0.0], [0.3, 0.0]], score=[0.9, 0.15]), 0.5)
        return {int(s): int(i) for s, i in zip(out.slot, out.track_id)}

    assert run(None) == {1: 0, 0: 1}  # the weak one continues track 0, the confident one is a new track
    assert run(0.5) == {0: 0}  # the weak one matched nothing and is below birth_score


def test_option_config_checks():
    cfg = _kalman({"association": "mahalanobis", "mahalanobis_gate": {"car": 2.5}, "giou_min": -0.2})
    assert cfg.mahalanobis_gate["car"] == 2.5 and cfg.mahalanobis_gate["pedestrian"] == 3.0
    assert set(cfg.giou_min.values()) == {-0.2}
    with pytest.raises(ValueError, match="association"):
        _kalman({"association": "giou_3d"})
    with pytest.raises(ValueError, match="giou_min"):
        _kalman({"giou_min": -1.0})
    with pytest.raises(ValueError, match="unknown class"):
        _kalman({"mahalanobis_gate": {"lorry": 2.0}})
    with pytest.raises(ValueError, match=r"eval\.kalman\.match_distance='wide': expected a number"):
        _kalman({"match_distance": "wide"})
    with pytest.raises(ValueError, match=r"eval\.kalman\.unknown_velocity_speed\.bus='fast': expected a number$"):
        _kalman({"unknown_velocity_speed": {"car": 6, "bus": "fast"}})
    with pytest.raises(ValueError, match=r"eval\.kalman\.max_age='old': expected an integer"):
        _kalman({"max_age": "old"})
    with pytest.raises(ValueError, match="eval.kalman.modes"):
        _kalman({"modes": []})
    speeds = _kalman({"unknown_velocity_speed": {"car": 6}}).unknown_velocity_speed
    assert speeds["car"] == 6.0 and speeds["bus"] == 0.0 and _kalman({}).unknown_velocity_speed is None


def test_folds_command_on_the_hand_made_dataroot(tiny_dataroot, tiny_gt_det, tmp_path, capsys):  # noqa: F811
    """Two leave-one-scene-out folds with a 2-point grid: one point leaves the options off, so the off row
    is that point and the on row the better of the two on the fold's tuning scene."""
    from streammotp.experiments import folds

    f = tmp_path / "splits.json"
    f.write_text(json.dumps({"both": ["scene-0001", "scene-0002"]}))
    out = tmp_path / "folds"
    grid = json.dumps([{"association": ["center"]}, {"association": ["mahalanobis"], "second_stage_score": [0.2]}])
    args = ["--dataroot", str(tiny_dataroot), "--version", TINY_VERSION, "--split", "both", "--splits-file", str(f),
            "--detections", str(tiny_gt_det), "--out", str(out), "--grid", grid, "--cache", str(tmp_path / "cache")]
    assert folds.main(args) == 0
    result = json.loads((out / "folds.json").read_text())
    assert json.loads((out / "splits.json").read_text()) == {"fold0_tune": ["scene-0002"], "fold0_test": ["scene-0001"],
                                                             "fold1_tune": ["scene-0001"], "fold1_test": ["scene-0002"]}
    assert [fd["test_scene"] for fd in result["folds"]] == ["scene-0001", "scene-0002"]
    assert all(fd["best_off"]["point"] == {"association": "center"} for fd in result["folds"])
    assert set(result["summary"]) == {"kalman legacy", "kalman synth", "kalman tuned, options off",
                                      "kalman tuned, options on"}
    assert all(0.0 <= fd["test"]["kalman legacy"]["amota"] <= 1.0 for fd in result["folds"])
    table = (out / "table.md").read_text()
    assert "| kalman tuned, options on |" in table and "+-" in table
    assert folds.main([*args[:-4], "--grid", '{"no_such_knob": [1]}']) == 2
    assert "no_such_knob" in capsys.readouterr().err
    assert folds.main([*args, "--eval-override", "eval.no_such_key=1"]) == 2
    assert "no_such_key" in capsys.readouterr().err
    assert folds.parse_overrides(["eval.gate_m={car:3.0}", "max_age=8"]) == {"gate_m": {"car": 3.0}, "max_age": 8}
    assert folds.main([*args[:5], "mini_val", *args[6:]]) == 2
