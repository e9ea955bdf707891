"""The demo's Setting 1 model: the second training process gets the demo's config and the user's overrides,
trained on GT detections (Setting 1's inputs) into the folder the demo reads it from."""

from __future__ import annotations

from pathlib import Path

from streammotp.demo import setting1_overrides
from streammotp.hydra_app import compose


def test_setting1_model_trains_the_demo_config_on_gt_detections_into_its_folder(tmp_path):
    run_dir = tmp_path / "runs" / "demo-setting1"
    user = [f"paths.root={tmp_path}", "seed=3", "detector=megvii"]
    cfg = compose(overrides=setting1_overrides(user, run_dir), return_hydra_config=True)
    demo = compose(overrides=["experiment=demo", *user])
    assert cfg.detector.name == "gt" and demo.detector.name == "megvii"
    assert cfg.seed == 3 and cfg.model == demo.model and cfg.train == demo.train
    assert Path(cfg.hydra.run.dir) == run_dir and cfg.logger.run_name == "demo-setting1"
