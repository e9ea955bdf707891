"""The simulator's parts on hand-made cases (occlusion, keyframe timing, paths, traffic), and the
synth command as a whole: determinism, and clear errors on bad configuration."""

from pathlib import Path

import numpy as np
import pytest

from streammotp.world.cli import compose, load_profiles, main
from streammotp.world.config import SynthConfig
from streammotp.world.paths import STEP_M, densify, sample_path
from streammotp.world.scene import SceneData, keyframe_times
from streammotp.world.sensing import sense


@pytest.fixture(scope="module")
def synth_cfg() -> SynthConfig:
    return SynthConfig.load(compose([]).synth)


def _scene(xy: list, size: list, buildings=np.zeros((0, 4, 2))) -> SceneData:
    n = len(xy)
    return SceneData(
        timestamps_us=np.array([0]), ego_xy=np.zeros((1, 2)), ego_yaw=np.zeros(1), ego_speed=np.zeros(1),
        category=["vehicle.car"] * n, size=np.asarray(size, float), z=np.asarray(size, float)[:, 2] / 2,
        xy=np.asarray(xy, float)[:, None, :], yaw=np.zeros((n, 1)), speed=np.zeros((n, 1)),
        parked=np.ones(n, bool), buildings=buildings, town_to_global=np.zeros(3))


def test_box_hidden_behind_a_bus_has_no_points(synth_cfg):
    bus, car = [2.9, 11.0, 3.4], [1.9, 4.5, 1.7]
    scene = _scene([[12.0, 0.0], [30.0, 0.0], [30.0, 12.0]], [bus, car, car])
    s = sense(scene, synth_cfg.lidar, synth_cfg.ego, 80.0, np.random.default_rng(0))
    assert s.visible[1, 0] == 0.0 and s.num_lidar[1, 0] == 0 and s.num_radar[1, 0] == 0
    assert s.visibility[1, 0] == 1
    assert s.visible[0, 0] == 1.0 and s.num_lidar[0, 0] > 100
    assert s.visible[2, 0] == 1.0 and s.num_lidar[2, 0] > 0


def test_a_low_object_does_not_hide_a_tall_one(synth_cfg):
    cone, bus = [0.4, 0.4, 1.0], [2.9, 11.0, 3.4]
    s = sense(_scene([[6.0, 0.0], [25.0, 0.0]], [cone, bus]), synth_cfg.lidar, synth_cfg.ego, 80.0,
              np.random.default_rng(0))
    assert s.visible[1, 0] == 1.0


def test_buildings_occlude(synth_cfg):
    wall = np.array([[[10.0, -20.0], [14.0, -20.0], [14.0, 20.0], [10.0, 20.0]]])
    s = sense(_scene([[30.0, 0.0], [5.0, 3.0]], [[1.9, 4.5, 1.7]] * 2, wall), synth_cfg.lidar, synth_cfg.ego, 80.0,
              np.random.default_rng(0))
    assert s.visible[0, 0] == 0.0 and s.num_lidar[0, 0] == 0
    assert s.visible[1, 0] == 1.0


def test_out_of_range_objects_are_not_annotated(synth_cfg):
    s = sense(_scene([[85.0, 0.0], [50.0, 0.0]], [[1.9, 4.5, 1.7]] * 2), synth_cfg.lidar, synth_cfg.ego, 80.0,
              np.random.default_rng(0))
    assert not s.annotated[0, 0] and s.annotated[1, 0]


def test_keyframes_are_2hz_with_jitter(synth_cfg):
    t = keyframe_times(synth_cfg, np.random.default_rng(0))
    gaps = np.diff(t)
    assert len(t) == 40 and t[0] == 0.0
    assert abs(gaps.mean() - 0.5) < 0.02 and gaps.std() > 0.005 and gaps.min() > 0.4 and gaps.max() < 0.6


def test_fillet_path_is_smooth_and_evenly_sampled():
    pts = densify(np.array([[0.0, 0.0], [50.0, 0.0], [50.0, 50.0]]), np.array([0.0, 10.0, 0.0]))
    step = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    assert np.allclose(step, STEP_M, atol=2e-3)  # arc length along the polyline; chords on the arc
    _, yaw = sample_path(pts, np.arange(0, len(pts) * STEP_M, STEP_M))
    turn = np.abs(np.diff(np.unwrap(yaw)))
    assert turn.max() < STEP_M / 10.0 * 1.5  # curvature bounded by the 10 m radius
    assert abs(np.unwrap(yaw)[-1] - np.pi / 2) < 0.05


def test_traffic_moves_and_obeys_physics(synth_cfg):
    from streammotp.world.scene import simulate_scene

    scene = simulate_scene(synth_cfg, np.random.default_rng(3))
    moving = ~scene.parked
    dt = np.diff(scene.timestamps_us) / 1e6
    v = np.linalg.norm(np.diff(scene.xy, axis=1), axis=-1) / dt
    assert np.percentile(v[moving], 99) < 25.0              # no teleporting
    assert (v[moving].max(axis=1) > 3.0).mean() > 0.2       # plenty of things move
    assert np.all(np.abs(np.diff(scene.xy[scene.parked], axis=1)) == 0)


def _synth(out: Path, *overrides: str) -> int:
    return main([f"out={out}", "progress=false", "synth.num_train_scenes=1", "synth.num_val_scenes=0",
                 "synth.frames_per_scene=8", "synth.detectors=[gt,centerpoint]", *overrides])


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_same_seed_same_bytes_different_seed_differs(tmp_path: Path):
    assert _synth(tmp_path / "a", "synth.seed=7") == 0
    assert _synth(tmp_path / "b", "synth.seed=7", "workers=2") == 0
    assert _synth(tmp_path / "c", "synth.seed=8") == 0
    a, b, c = _files(tmp_path / "a"), _files(tmp_path / "b"), _files(tmp_path / "c")
    assert "detections/centerpoint.json" in a and "v1.0-trainval/sample_annotation.json" in a
    assert a == b
    assert {k for k in a if not k.endswith('.png')} == {k for k in c if not k.endswith('.png')}
    assert a["v1.0-trainval/sample_annotation.json"] != c["v1.0-trainval/sample_annotation.json"]
    assert a["detections/centerpoint.json"] != c["detections/centerpoint.json"]


def test_bad_configuration_is_named(tmp_path: Path, capsys):
    with pytest.raises(ValueError, match="nosuchdet"):
        _synth(tmp_path / "x", "synth.detectors=[nosuchdet]")
    with pytest.raises(ValueError, match="synth.town.blok_min_m"):
        _synth(tmp_path / "x", "+synth.town.blok_min_m=3")
    with pytest.raises(ValueError, match="synth.town.block_min_m='wide': expected a number"):
        _synth(tmp_path / "x", "synth.town.block_min_m=wide")
    with pytest.raises(ValueError, match=r"synth.classes.bus.size_mean=\[2.9, 11.0\]: expected a list of 3 values"):
        _synth(tmp_path / "x", "synth.classes.bus.size_mean=[2.9,11.0]")
    with pytest.raises(ValueError, match="missing config key synth.seed"):
        _synth(tmp_path / "x", "~synth.seed")
    with pytest.raises(ValueError, match="frames_per_scene"):
        _synth(tmp_path / "x", "synth.frames_per_scene=1")
    with pytest.raises(ValueError, match="at most"):
        _synth(tmp_path / "x", "synth.num_val_scenes=151")
    assert main(["progress=false"]) == 2
    assert "out=" in capsys.readouterr().err
    with pytest.raises(ValueError, match="json.yaml.*profile"):
        load_profiles(("json",))


def test_buildings_stand_between_the_roads(synth_cfg):
    from streammotp.world.town import make_town

    town = make_town(synth_cfg.town, np.random.default_rng(0))
    b = town.buildings(-200.0, -100.0, 300.0, 150.0)
    assert len(b) >= 4
    centres = np.stack([(b[:, 0] + b[:, 2]) / 2, (b[:, 1] + b[:, 3]) / 2], axis=1)
    assert np.all((centres[:, 0] > -200 - 200) & (centres[:, 0] < 300 + 200))
    assert np.all((centres[:, 1] > -100 - 200) & (centres[:, 1] < 150 + 200))
    corners = np.concatenate([b[:, [0, 1]], b[:, [2, 3]], b[:, [0, 3]], b[:, [2, 1]], centres])
    assert not town.on_carriageway(corners).any()
